#include "core/simulation.hpp"

#include <tbb/blocked_range.h>

#include <algorithm>
#include <map>
#include <numeric>
#include <unordered_map>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "core/errors.hpp"
#include "core/exact_sum.hpp"
#include "core/observables.hpp"
#include "core/scene_kernels.hpp"
#include "core/state_gather.hpp"

namespace granpack {

Simulation::Simulation(SceneConfig config, ParticleStore particles, Domain* domain)
    : config_(std::move(config)),
      particles_(std::move(particles)),
      neighbors_(config_.skin),
      springs_(config_.contact),
      domain_(domain) {
  // Under MPI, rank 0 starts with every particle; the first rebuild distributes them.
  if (parallel() && domain_->rank() != 0) particles_.filter(std::vector<uint8_t>(particles_.size(), 0));
  n_owned_ = particles_.size();
  if (parallel()) predicted_build_ = &neighbors_.positions_at_build();
  history_ = declared_history(config_.contact);
  // Rolling needs a contact that sticks: without friction nothing rolls rather than slides.
  if (config_.contact.has_rolling() && !config_.contact.has_friction())
    throw std::invalid_argument("rolling resistance needs sliding friction (mu or mu_wall > 0)");
  walls_.count = wall_count();
  enable_histories();
  build_graph();
}

// The history channels the scene's laws declare, per pair and against the walls. A list
// restored with other channels keeps the scene's: the missing ones start at rest.
void Simulation::enable_histories() {
  if (history_ && config_.container) particles_.enable_wall_history(history_, wall_count());
  if (pairs_.channels == history_) return;
  pairs_.channels = history_;
  for (size_t c = 0; c < kHistoryChannels; ++c)
    if (!pairs_.keeps(c)) pairs_.history[c].clear();
  if (pairs_.i_offsets.size() == particles_.size() + 1) build_pair_entries(particles_, pairs_);
}

// What the last step agreed for the next (the rebuild decision, its kinetic energy) no
// longer holds once the particles changed between steps; every rank forgets it together.
void Simulation::forget_step_agreement() {
  agreed_rebuild_.reset();
  kinetic_ = {};
}

void Simulation::drop_ghosts() {
  std::vector<uint8_t> keep(particles_.size(), 0);
  std::fill(keep.begin(), keep.begin() + static_cast<long>(n_owned_), 1);
  particles_.filter(keep);
}

void Simulation::particles_changed() {
  forget_step_agreement();
  enable_histories();
  set_up_ = false;
  build_graph();  // the frozen feature may have appeared
}

int64_t Simulation::remove_particles_below(double z_cut) {
  // Decided on positions, which every rank also holds for its ghosts: both ends of a
  // pair between ranks agree on whether it goes.
  const size_t n = particles_.size();
  std::vector<uint8_t> leaving(n, 0);
  int64_t removed = 0;
  for (size_t k = 0; k < n; ++k)
    if (!particles_.is_frozen(k) && particles_.position[k].z < z_cut) {
      leaving[k] = 1;
      removed += k < n_owned_;
    }
  if (parallel()) removed = domain_->sum(removed);
  if (removed == 0) return 0;
  book_removal(leaving);
  forget_step_agreement();
  if (parallel()) {
    refresh_decomposition(&leaving);
  } else {
    const std::vector<PairHistory> history = touching_pair_history(&leaving);
    std::vector<uint8_t> keep(n);
    for (size_t k = 0; k < n; ++k) keep[k] = !leaving[k];
    particles_.filter(keep);
    n_owned_ = particles_.size();
    neighbors_.rebuild(particles_, pairs_, SIZE_MAX, &history);
  }
  walls_.reset_from_history(particles_);
  return removed;
}

// The ledger keeps what the leaving particles take: their kinetic energy and the springs
// of their contacts (each pair once: by the owner of i; walls by the owner).
void Simulation::book_removal(const std::vector<uint8_t>& leaving) {
  const auto& p = particles_;
  for (size_t k = 0; k < n_owned_; ++k) {
    if (!leaving[k]) continue;
    energy_.removed_kinetic += kinetic_energy_of(p, k);
    // Their share of the last step's power leaves the trapezoid of the next.
    StepTotals share;
    add_power(p, k, config_.gravity, config_.drag, share);
    energy_.last_power -= share.power;
    energy_.last_gravity -= share.gravity_power;
    energy_.last_drag -= share.drag_power;
  }
  for (size_t k = 0; k < pairs_.size(); ++k) {
    const uint32_t a = pairs_.i[k], b = pairs_.j[k];
    if (pairs_.touching[k] && a < n_owned_ && (leaving[a] || leaving[b]))
      energy_.removed_elastic += springs_.pair(view(), k);
  }
  if (config_.container && walls_.size() == p.size())
    config_.container->for_each_wall([&](const auto& wall, size_t i) {
      for (size_t k = 0; k < n_owned_; ++k)
        if (leaving[k] && walls_.touching[i][k])
          energy_.removed_elastic += springs_.wall(view(), wall.gap(p.position[k]), k, i);
    });
}

void Simulation::insert(const std::vector<ParticleStore::NewParticle>& added) {
  const bool had_frozen = particles_.has_frozen();
  // Every rank sees the same list: all enable the frozen handling together.
  if (!had_frozen && std::any_of(added.begin(), added.end(), [](const auto& a) { return a.frozen; })) {
    particles_.enable_frozen();
    build_graph();
  }
  // Under MPI every rank computes the same insertion; rank 0 takes the particles in (as
  // owned, before its ghosts) and the next rebuild, which the size change forces,
  // moves them to their slabs (every rank decides it anew).
  forget_step_agreement();
  if (parallel() && domain_->rank() != 0) return;
  if (parallel()) drop_ghosts();
  for (const auto& a : added) {
    particles_.append(a);
    Vec3& f = particles_.force.back();
    f = Vec3{0.0, 0.0, a.mass * -config_.gravity};
    f -= config_.drag * a.velocity;
    if (a.frozen) continue;
    // The ledger counts what the newcomers bring, and their share of the step power.
    const double rad = 0.5 * a.diameter;
    energy_.inserted_kinetic += 0.5 * a.mass * norm2(a.velocity) + 0.2 * a.mass * rad * rad * norm2(a.angular_velocity);
    energy_.last_power += dot(f, a.velocity);
    energy_.last_gravity += a.mass * -config_.gravity * a.velocity.z;
    energy_.last_drag += -config_.drag * norm2(a.velocity);
  }
  n_owned_ = particles_.size();
  neighbors_.invalidate();  // rebuild (and, under MPI, redistribute) at the next step
}

// The cost model of the balance, in units of half the cost of checking one listed pair
// (each pair is shared by its two particles), from stage timings on one thread of the
// shared settled pack: a listed pair that does not touch costs 4.8 ns (from the change
// with the skin: 3.4 more pairs per particle at skin 0.6 than at 0.2), a touching pair
// about 41 ns, a particle's own stages (integration, walls, body forces) about 23 ns.
constexpr int64_t kParticleCost = 10;      // 2 x 23 / 4.8
constexpr int64_t kListedPairCost = 1;     // per particle of the pair
constexpr int64_t kTouchingPairExtra = 7;  // per particle, beyond the listed cost (41 / 4.8 - 1)
constexpr int64_t kWallContactCost = 17;   // a whole contact, one particle: 2 x 41 / 4.8

// The history of the touching pairs by id pair (what a rebuild carries), without the
// pairs of particles flagged in `leaving` (indices of this rank's store).
std::vector<PairHistory> Simulation::touching_pair_history(const std::vector<uint8_t>* leaving) const {
  std::vector<PairHistory> history;
  if (!pairs_.keeps_history()) return history;
  for (size_t k = 0; k < pairs_.size(); ++k) {
    if (!pairs_.touching[k]) continue;
    const uint32_t a = pairs_.i[k], b = pairs_.j[k];
    if (leaving && ((*leaving)[a] || (*leaving)[b])) continue;
    history.push_back(
        {particles_.id[a], particles_.id[b], particles_.position[a].z, particles_.position[b].z, pairs_.history_of(k)});
  }
  return history;
}

// Migration, balancing and new ghosts at a rebuild: the history of every touching pair
// travels by id pair, the owned particles are sorted by cell, the ghosts appended behind.
// With `leaving` (between steps), the flagged particles are removed first.
void Simulation::refresh_decomposition(const std::vector<uint8_t>* leaving) {
  std::vector<PairHistory> history = touching_pair_history(leaving);
  // Each owned particle's cost: itself, its share of the pairs of the old list (more for
  // those touching), and its wall contacts.
  std::vector<int64_t> cost(n_owned_, kParticleCost);
  auto pair_cost = [&](uint32_t e) { return kListedPairCost + kTouchingPairExtra * pairs_.touching[e]; };
  if (pairs_.i_offsets.size() == particles_.size() + 1 && pairs_.j_offsets.size() == particles_.size() + 1)
    for (size_t k = 0; k < n_owned_; ++k) {
      for (uint32_t e = pairs_.i_offsets[k]; e < pairs_.i_offsets[k + 1]; ++e) cost[k] += pair_cost(e);
      for (uint32_t e = pairs_.j_offsets[k]; e < pairs_.j_offsets[k + 1]; ++e)
        cost[k] += pair_cost(pairs_.j_entries[e]);
    }
  if (walls_.size() == particles_.size())
    for (size_t w = 0; w < walls_.count; ++w)
      for (size_t k = 0; k < n_owned_; ++k) cost[k] += kWallContactCost * walls_.touching[w][k];
  drop_ghosts();
  if (leaving) {
    std::vector<uint8_t> keep(n_owned_);
    for (size_t k = 0; k < n_owned_; ++k) keep[k] = !(*leaving)[k];
    particles_.filter(keep);
    size_t w = 0;
    for (size_t k = 0; k < n_owned_; ++k)
      if (keep[k]) cost[w++] = cost[k];
    cost.resize(w);
  }
  domain_->balance(particles_, cost);
  // A removal runs between steps: the next half kick reads the migrants' forces.
  domain_->migrate(particles_, history, leaving ? kAllFields : kMigrantFields);
  double dmax = 0.0;
  for (double d : particles_.diameter) dmax = std::max(dmax, d);
  dmax = domain_->max(dmax);
  sort_by_cell(particles_, std::max(dmax + config_.skin, 1e-12));
  n_owned_ = particles_.size();
  domain_->build_ghosts(particles_, dmax + config_.skin);
  neighbors_.rebuild(particles_, pairs_, n_owned_, &history);
  split_rows_at_ghosts();
}

// Under MPI every rank rebuilds or none does. The decision was agreed at the end of the
// last step from the predicted positions, unless something changed the particles since
// (then it is agreed now, one more reduction). The local check must agree with the
// prediction: a rank that moved too far while the others were told it would not is a
// bug, and it stops the run rather than miss a contact.
bool Simulation::agree_on_rebuild(bool local) {
  const std::optional<bool> agreed = agreed_rebuild_;
  agreed_rebuild_.reset();
  if (!agreed) return domain_->any(local);
  if (local && !*agreed)
    throw std::logic_error("a particle moved past half the skin although the step's prediction said none would");
  return *agreed;
}

void Simulation::split_rows_at_ghosts() {
  interior_rows_.clear();
  boundary_rows_.clear();
  for (size_t a = 0; a < particles_.size(); ++a) {
    const uint32_t first = pairs_.i_offsets[a], last = pairs_.i_offsets[a + 1];
    if (first == last) continue;  // no pairs as i: its partial sums stay zero
    bool ghost = a >= n_owned_;
    for (uint32_t k = first; k < last && !ghost; ++k) ghost = pairs_.j[k] >= n_owned_;
    (ghost ? boundary_rows_ : interior_rows_).push_back(static_cast<uint32_t>(a));
  }
}

int64_t Simulation::global_particle_count() const {
  return domain_ ? domain_->sum(static_cast<int64_t>(owned_count())) : static_cast<int64_t>(particles_.size());
}

int64_t Simulation::global_max_id() const {
  int64_t m = 0;
  for (size_t k = 0; k < owned_count(); ++k) m = std::max(m, particles_.id[k]);
  return domain_ ? domain_->max_int(m) : m;
}

ParticleStore Simulation::particles_between(double zlo, double zhi) const {
  if (domain_) return domain_->gather_near(particles_, owned_count(), zlo, zhi);
  ParticleStore out;
  for (size_t k = 0; k < particles_.size(); ++k)
    if (particles_.position[k].z >= zlo && particles_.position[k].z < zhi)
      out.append({particles_.id[k], particles_.position[k], particles_.velocity[k], particles_.angular_velocity[k],
                  particles_.diameter[k], particles_.mass[k], particles_.is_frozen(k)});
  return out;
}

void Simulation::replace_particles(ParticleStore particles) {
  particles_ = std::move(particles);
  if (parallel() && domain_->rank() != 0) particles_.filter(std::vector<uint8_t>(particles_.size(), 0));
  n_owned_ = particles_.size();
  energy_ = EnergyLedger{};  // the books start again with the loaded state
  pairs_ = PairList{};
  walls_ = WallContacts{};
  walls_.count = wall_count();
  neighbors_.invalidate();  // the next rebuild gives the history arrays (particles_changed marks them)
  particles_changed();
}

void Simulation::restore_contact_history(const std::vector<ContactRecord>& records) {
  if (!history_) return;
  if (neighbors_.needs_rebuild(particles_)) neighbors_.rebuild(particles_, pairs_);
  std::unordered_map<int64_t, size_t> index;
  for (size_t k = 0; k < particles_.size(); ++k) index.emplace(particles_.id[k], k);
  // A record's history, in the channels the scene keeps (a wall it lacks keeps none).
  std::map<std::pair<int64_t, int64_t>, const ContactRecord*> pair_history;
  for (const auto& r : records) {
    auto it = index.find(r.i);
    if (it == index.end()) continue;
    const size_t wall = Container::wall_slot(r.j);
    if (wall < kMaxWalls) {
      particles_.set_wall_history(wall, it->second, r.history);
    } else if (r.j >= 0) {
      pair_history[{std::min(r.i, r.j), std::max(r.i, r.j)}] = &r;
    }
  }
  for (size_t k = 0; k < pairs_.size(); ++k) {
    auto it = pair_history.find({particles_.id[pairs_.i[k]], particles_.id[pairs_.j[k]]});
    if (it != pair_history.end()) {
      pairs_.set_history(k, it->second->history);
      pairs_.touching[k] = 1;
    }
  }
  if (config_.container) walls_.reset_from_history(particles_);  // the loaded wall histories touch
  // Under MPI this rank's list holds all its particles without ghosts: the next step
  // distributes them, carrying this history.
  if (parallel()) {
    neighbors_.invalidate();
    forget_step_agreement();
  }
}

// The gathered state of a run on several ranks, in id order, on rank 0.
SimulationState Simulation::capture_parallel() const {
  GatheredContacts g = gather_in_id_order(*domain_, view());
  SimulationState s;
  s.particles = std::move(g.particles);
  s.pairs = std::move(g.pairs);
  s.walls = std::move(g.walls);
  s.step = step_;
  s.drag = config_.drag;
  s.max_overlap = max_overlap_;
  s.set_up = set_up_;
  s.energy = ledger_over_ranks();
  return s;  // positions_at_build empty: the resumed run rebuilds at its first step
}

SimulationState Simulation::capture() const {
  if (parallel()) return capture_parallel();
  SimulationState s;
  s.particles = particles_;
  s.pairs = pairs_;
  s.walls = walls_;
  s.positions_at_build = neighbors_.positions_at_build();
  s.step = step_;
  s.drag = config_.drag;
  s.max_overlap = max_overlap_;
  s.set_up = set_up_;
  s.energy = energy_;
  return s;
}

void Simulation::restore(SimulationState s) {
  const bool frozen = particles_.has_frozen() || s.particles.has_frozen();
  particles_ = std::move(s.particles);
  if (parallel() && frozen) particles_.enable_frozen();  // same features on every rank
  n_owned_ = particles_.size();
  pairs_ = std::move(s.pairs);
  walls_ = std::move(s.walls);
  neighbors_.set_positions_at_build(std::move(s.positions_at_build));
  if (walls_.size() != particles_.size() || walls_.count != wall_count()) {
    walls_.count = wall_count();
    walls_.reset_from_history(particles_);
  }
  if (parallel()) neighbors_.invalidate();  // distribute the particles at the first step
  forget_step_agreement();
  step_ = s.step;
  config_.drag = s.drag;
  max_overlap_ = s.max_overlap;
  energy_ = s.energy;
  enable_histories();
  build_graph();
  set_up_ = s.set_up;
}

void Simulation::set_outlet_open(bool open) {
  if (!config_.container || config_.container->outlet_open == open) return;
  config_.container->outlet_open = open;
  build_graph();
}

void Simulation::set_drag(double b) {
  if (b == config_.drag) return;
  config_.drag = b;
  build_graph();
}

void Simulation::add_force_stages(StepGraph& g, const SceneKernels& k) {
  const bool walls = config_.container.has_value();
  const auto& pair_fn = k.pairs;
  const auto& wall_fn = k.walls;
  g.add({"neighbors", {}, {"positions"}, {"pair_list"}, [this] {
           bool rebuild = neighbors_.needs_rebuild(particles_);
           if (parallel()) rebuild = agree_on_rebuild(rebuild);
           if (rebuild) {
             if (parallel())
               refresh_decomposition();
             else
               neighbors_.rebuild(particles_, pairs_);
             // The rebuild reordered the particles: wall results start afresh (the wall
             // history moved with the particles; touching contacts are recomputed now).
             walls_.reset_from_history(particles_);
           } else if (parallel()) {
             domain_->begin_ghost_update(particles_);  // finished by ghost_exchange
             ghost_update_pending_ = true;
           }
           if (walls_.size() != particles_.size()) walls_.reset_from_history(particles_);
         }});
  // Walls after the pairs (optional need) rather than beside them: two loops sharing the
  // cores lose the cache affinity of the static partition (16.1 against 13.3 M
  // particle-steps/s at 2 threads on the shared packing, docs/BENCHMARKS.md).
  if (!parallel()) {
    g.add({"pair_forces", {"pair_list"}, {}, {"pair_contacts"}, [this, pair_fn] {
             pair_overlap_ = pair_fn(std::nullopt);
           }});
    if (walls)
      g.add({"wall_forces", {"pair_list"}, {"pair_contacts"}, {"wall_contacts"}, [this, wall_fn] {
               wall_overlap_ = wall_fn();
             }});
  } else {
    // The ghost update travels while the pairs among owned particles and the walls are
    // evaluated; the pairs with ghosts follow once it has arrived. The split changes no
    // sum: each particle's pairs as i stay together, in the same order.
    g.add({"pair_forces(interior)", {"pair_list"}, {}, {"interior_contacts"}, [this, pair_fn] {
             // In slices, with a poke at MPI between them: a transport moves a large message
             // only inside an MPI call, so the ghost update travels during the slices.
             constexpr size_t kSlices = 4;
             const size_t n = interior_rows_.size();
             interior_overlap_ = 0.0;
             for (size_t s = 0; s < kSlices; ++s) {
               const size_t lo = n * s / kSlices, hi = n * (s + 1) / kSlices;
               interior_overlap_ = std::max(interior_overlap_, pair_fn(Rows(interior_rows_).subspan(lo, hi - lo)));
               if (ghost_update_pending_) domain_->progress_ghost_update();
             }
           }});
    if (walls)
      g.add({"wall_forces", {"pair_list"}, {"interior_contacts"}, {"wall_contacts"}, [this, wall_fn] {
               wall_overlap_ = wall_fn();
             }});
    g.add({"ghost_exchange", {"pair_list"}, {"interior_contacts", "wall_contacts"}, {"ghosts"}, [this] {
             if (!ghost_update_pending_) return;  // a rebuild step sent whole ghosts
             domain_->finish_ghost_update(particles_, n_owned_);
             ghost_update_pending_ = false;
           }});
    g.add({"pair_forces(boundary)", {"ghosts"}, {}, {"pair_contacts"}, [this, pair_fn] {
             pair_overlap_ = pair_fn(Rows(boundary_rows_));
           }});
  }

  const bool body = static_cast<bool>(k.body_forces);
  std::vector<std::string> gather_out{"contact_forces"};
  if (!body) gather_out.push_back("forces");
  g.add({"gather", {"pair_contacts"}, {"wall_contacts"}, gather_out, [this, gather = k.gather] {
           gather();
           max_overlap_ = std::max({pair_overlap_, interior_overlap_, wall_overlap_});
         }});
  // After the gather (it adds to the torques the gather wrote); beside the body forces,
  // which write the forces only.
  if (k.rolling) g.add({"rolling_resistance", {"contact_forces"}, {}, {"rolling_torques"}, k.rolling});
  if (body) g.add({k.body_forces_name, {"contact_forces"}, {}, {"forces"}, k.body_forces});
}

std::vector<std::pair<std::string, double>> Simulation::stage_seconds() const {
  std::map<std::string, double> sum;
  for (const auto& [n, t] : retired_stage_seconds_) sum[n] += t;
  if (graph_)
    for (const auto& [n, t] : graph_->stage_seconds()) sum[n] += t;
  return {sum.begin(), sum.end()};
}

void Simulation::build_graph() {
  if (graph_)
    for (auto& st : graph_->stage_seconds()) retired_stage_seconds_.push_back(st);
  graph_ = std::make_unique<StepGraph>();
  force_graph_ = std::make_unique<StepGraph>();
  const SceneKernels k = select_kernels(config_, {particles_, pairs_, walls_, n_owned_, update_shear_});
  graph_->add({"initial_integrate", {}, {}, {"positions"}, k.first_half});
  add_force_stages(*graph_, k);
  graph_->add({"final_integrate", {"forces"}, {"rolling_torques"}, {"velocities"}, [this, half = k.second_half] {
                 totals_ = half(predicted_build_, rebuild_limit2(), kinetic_each_step_);
               }});
  graph_->compile();

  add_force_stages(*force_graph_, k);
  force_graph_->compile();
}

// The team of the step's loops: one thread per slot of the arena the step runs in, while
// the threads of all ranks on this machine fit its cores (a team spins between stages:
// on shared cores its threads would wait for each other's turn); none on one slot.
ThreadTeam* Simulation::step_team() {
  if (!config_.thread_team) return nullptr;
  const int threads = tbb::this_task_arena::max_concurrency();
  if (threads <= 1) return nullptr;
  // Asked once: the count is read from a file (a system call per step was 20 % of a
  // small pack's step on two ranks).
  static const auto cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const int ranks_here = domain_ ? domain_->ranks_on_node() : 1;
  if (threads * ranks_here > cores || threads > static_cast<int>(ThreadTeam::kMaxSize)) return nullptr;
  if (!team_ || team_->size() != static_cast<unsigned>(threads))
    team_ = std::make_unique<ThreadTeam>(static_cast<unsigned>(threads));
  return team_.get();
}

void Simulation::setup() {
  update_shear_ = false;
  if (ThreadTeam* team = step_team()) {
    TeamScope scope(team);
    force_graph_->run_in_order();
  } else {
    force_graph_->run();
  }
  update_shear_ = true;
  set_up_ = true;
  if (parallel()) max_overlap_ = domain_->max(max_overlap_);
  check_sound(true);  // nothing moved; only the (agreed) overlap can fail
  const StepTotals t = step_power(particles_, config_.gravity, config_.drag, n_owned_);
  if (!energy_.started) {
    energy_.started = true;
    // Particles inserted before the first step are already in inserted_kinetic.
    energy_.kinetic_start = kinetic_energy() - energy_.inserted_kinetic;
    energy_.elastic_start = elastic_energy();
  }
  energy_.last_power = t.power, energy_.last_gravity = t.gravity_power, energy_.last_drag = t.drag_power;
}

void Simulation::step(int64_t n) {
  if (!set_up_) setup();
  const double half_dt = 0.5 * config_.dt;
  for (int64_t s = 0; s < n; ++s) {
    // A small scene steps on this thread alone (SceneConfig::threads_from_particles: on the
    // shared pack cut to its lowest 1,000 / 2,000 / 3,000 spheres, 2 threads ran at 0.58 /
    // 0.74 / 1.25 of 1 thread's rate, docs/BENCHMARKS.md); no bit depends on the choice.
    if (particles_.size() < config_.threads_from_particles && tbb::this_task_arena::max_concurrency() > 1) {
      // The calling thread takes the arena's one slot (reserved for it: no worker joins),
      // so the stages and any MPI call in them stay on the thread that made the step.
      if (!serial_) serial_ = std::make_unique<tbb::task_arena>(1, 1);
      serial_->execute([this] { graph_->run(); });
    } else if (ThreadTeam* team = step_team()) {
      // The stages in order on this thread, each stage's loops on the team.
      TeamScope scope(team);
      graph_->run_in_order();
    } else {
      graph_->run();
    }
    ++step_;
    if (parallel()) {
      // Every rank stops together, with the same message source: the overlap and the
      // soundness are agreed first, and the next step's rebuild with them (one reduction).
      StepAgreement a{max_overlap_, totals_.ok ? 0.0 : 1.0, totals_.will_move_past_skin ? 1.0 : 0.0, totals_.kinetic,
                      totals_.mobile};
      domain_->agree(a);
      max_overlap_ = a.max_overlap;
      totals_.ok = a.unsound == 0.0;
      agreed_rebuild_ = a.rebuild != 0.0;
      totals_.kinetic = a.kinetic;
      totals_.mobile = a.mobile;
    }
    // The kinetic energy of this step, for whoever asks before the next (relax, the log).
    if (kinetic_each_step_)
      kinetic_ = {step_, totals_.kinetic, totals_.mobile};
    else
      kinetic_.step = -1;  // summed on demand
    check_sound(totals_.ok);
    energy_.work += half_dt * (energy_.last_power + totals_.power);
    energy_.work_gravity += half_dt * (energy_.last_gravity + totals_.gravity_power);
    energy_.work_drag += half_dt * (energy_.last_drag + totals_.drag_power);
    energy_.last_power = totals_.power, energy_.last_gravity = totals_.gravity_power;
    energy_.last_drag = totals_.drag_power;
  }
}

double Simulation::elastic_energy() const {
  const double e = springs_.total(view());
  return parallel() ? domain_->sum(e) : e;
}

// Each rank books its own particles' work; the run's ledger has the sums (one reduction).
EnergyLedger Simulation::ledger_over_ranks() const {
  EnergyLedger l = energy_;
  if (!parallel()) return l;
  double v[] = {l.work,         l.work_gravity, l.work_drag,       l.inserted_kinetic, l.last_power,
                l.last_gravity, l.last_drag,    l.removed_kinetic, l.removed_elastic};
  domain_->sum(v, 9);
  l.work = v[0], l.work_gravity = v[1], l.work_drag = v[2], l.inserted_kinetic = v[3];
  l.last_power = v[4], l.last_gravity = v[5], l.last_drag = v[6];
  l.removed_kinetic = v[7], l.removed_elastic = v[8];
  return l;
}

EnergyBalance Simulation::energy_balance() const {
  EnergyBalance b{};
  b.kinetic = kinetic_energy();
  b.elastic = elastic_energy();
  const EnergyLedger l = ledger_over_ranks();
  b.gravity_work = l.work_gravity;
  b.inserted_kinetic = l.inserted_kinetic;
  b.initial = l.kinetic_start + l.elastic_start;
  b.removed = l.removed_kinetic + l.removed_elastic;
  const double contact_work = l.work - l.work_gravity - l.work_drag;
  // Springs that left with removed particles were stored, not dissipated.
  b.dissipated_contacts = -contact_work - (b.elastic + l.removed_elastic - l.elastic_start);
  b.dissipated_drag = -l.work_drag;
  const double input = b.gravity_work + b.inserted_kinetic + b.initial;
  b.residual = input - (b.kinetic + b.elastic + b.dissipated_contacts + b.dissipated_drag + b.removed);
  const double scale = std::fabs(b.gravity_work) + b.inserted_kinetic + b.initial;
  b.relative_residual = scale > 0 ? b.residual / scale : 0.0;
  return b;
}

void Simulation::check_sound(bool finite_and_inside) const {
  const auto reason =
      unsound_state(particles_, config_.container, finite_and_inside, max_overlap_, config_.max_overlap);
  if (!reason) return;
  std::ostringstream msg;
  msg << "numerical instability at step " << step_ << " (t = " << time() << "): " << *reason;
  throw InstabilityError(msg.str());
}

double Simulation::kinetic_energy() const {
  if (kinetic_.step == step_) return kinetic_.sum.value();  // summed by the step itself
  const auto& p = particles_;
  // Exact, order-independent sum: the relax threshold then sees the same bits whatever
  // the thread count or the storage order of the particles.
  const ExactSum sum = reduce_parts(
      tbb::blocked_range<size_t>(0, n_owned_, kGrain), ExactSum{},
      [&](const tbb::blocked_range<size_t>& r, ExactSum acc) {
        for (size_t k = r.begin(); k < r.end(); ++k) acc.add(kinetic_energy_of(p, k));
        return acc;
      },
      [](ExactSum a, const ExactSum& b) { return a += b; });
  return parallel() ? domain_->sum(sum).value() : sum.value();
}

double Simulation::kinetic_energy_per_particle() const {
  int64_t n = 0;
  if (kinetic_.step == step_) {
    n = kinetic_.mobile;
  } else {
    for (size_t k = 0; k < n_owned_; ++k) n += !particles_.is_frozen(k);
    if (parallel()) n = domain_->sum(n);
  }
  return n == 0 ? 0.0 : kinetic_energy() / static_cast<double>(n);
}

std::vector<ContactRecord> Simulation::contacts() const { return contact_records(view()); }

RunObservables Simulation::observables() const {
  LocalObservables o = local_observables(view());
  if (parallel()) {
    o.max_v2 = domain_->max(o.max_v2);
    o.pile_top = domain_->max(o.pile_top);
    o.mobile = domain_->sum(o.mobile);
    o.contact_ends = domain_->sum(o.contact_ends);
  }
  const double coordination = o.mobile > 0 ? static_cast<double>(o.contact_ends) / static_cast<double>(o.mobile) : 0.0;
  return {std::sqrt(o.max_v2), coordination, o.pile_top};
}

double largest_safe_timestep(const ContactParams& c, double lightest_mass) {
  const double meff = 0.5 * lightest_mass;
  const double undamped = M_PI * std::sqrt(meff / c.kn);
  double tc = hooke_contact_time(c.kn, c.gamma_n, meff);
  // (The rolling spring, 2.25 mu_r^2 k_n by default, is softer than the normal one.)
  if (!std::isfinite(tc)) tc = undamped;  // overdamped: the elastic time scale still applies
  tc = std::min(tc, undamped * 2.0);
  // Explicit damping is stable for dt * gamma < 2; keep a factor 10 margin like t_c/10.
  double dt = tc / 10.0;
  const double gmax = std::max({c.gamma_n, c.gamma_t, c.rolling_damping});
  if (gmax > 0.0) dt = std::min(dt, 0.2 / gmax);
  return dt;
}

}  // namespace granpack
