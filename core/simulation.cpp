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
      neighbors_(config_.skin, config_.dt),
      springs_(config_.contact),
      domain_(domain),
      share_(make_run_share(domain, config_.skin)) {
  share_->keep_initial_share(particles_);
  n_owned_ = particles_.size();
  predicted_build_ = share_->rebuild_prediction(neighbors_);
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
  share_->forget_agreement();
  kinetic_ = {};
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
  removed = share_->sum(removed);
  if (removed == 0) return 0;
  book_removal(leaving);
  forget_step_agreement();
  share_->remove(data(), leaving);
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
  if (!share_->take_new_particles(data())) return;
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

int64_t Simulation::global_particle_count() const { return share_->sum(static_cast<int64_t>(owned_count())); }

int64_t Simulation::global_max_id() const {
  int64_t m = 0;
  for (size_t k = 0; k < owned_count(); ++k) m = std::max(m, particles_.id[k]);
  return share_->max(m);
}

ParticleStore Simulation::particles_between(double zlo, double zhi) const {
  return share_->particles_between(particles_, owned_count(), zlo, zhi);
}

void Simulation::replace_particles(ParticleStore particles) {
  particles_ = std::move(particles);
  share_->keep_initial_share(particles_);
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
  share_->particles_replaced(data(), false);
  forget_step_agreement();
}

// The gathered state of a run on several ranks, in id order, on rank 0.
SimulationState Simulation::gathered_state(GatheredContacts g) const {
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
  if (std::optional<GatheredContacts> g = share_->gather(view())) return gathered_state(std::move(*g));
  SimulationState s;
  s.particles = particles_;
  s.pairs = pairs_;  // its results settled by view() above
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
  n_owned_ = particles_.size();
  pairs_ = std::move(s.pairs);
  walls_ = std::move(s.walls);
  walls_.forget_candidates();  // tested in full until the next rebuild
  neighbors_.set_positions_at_build(std::move(s.positions_at_build));
  if (walls_.size() != particles_.size() || walls_.count != wall_count()) {
    walls_.count = wall_count();
    walls_.reset_from_history(particles_);
  }
  share_->particles_replaced(data(), frozen);  // under MPI the first step distributes them
  forget_step_agreement();
  step_ = s.step;
  config_.drag = s.drag;
  max_overlap_ = s.max_overlap;
  energy_ = s.energy;
  enable_histories();
  build_graph();
  set_up_ = s.set_up;
}

bool Simulation::forces_current() const {
  const bool here = set_up_ && pairs_.i_offsets.size() == particles_.size() + 1 && walls_.size() == particles_.size();
  return share_->max(int64_t{here ? 0 : 1}) == 0;
}

void Simulation::set_outlet_open(bool open) {
  if (!config_.container || config_.container->outlet_open == open) return;
  config_.container->outlet_open = open;
  walls_.forget_candidates();  // the plate back may touch spheres that were far from the open outlet
  build_graph();
}

void Simulation::set_drag(double b) {
  if (b == config_.drag) return;
  config_.drag = b;
  build_graph();
}

void Simulation::add_force_stages(StepGraph& g, const SceneKernels& k, StepProducts& out) {
  g.add({"neighbors", {}, {"positions"}, {"pair_list"}, [this] {
           // A rebuild reorders the particles: wall results start afresh (the wall history
           // moved with the particles; touching contacts are recomputed now).
           const bool rebuilt = share_->refresh_neighbors(data());
           if (rebuilt || walls_.size() != particles_.size()) walls_.reset_from_history(particles_);
           // The positions of the rebuild: the walls' candidates are chosen from them, within
           // the skin, the farthest any particle moves before the next rebuild (MoveBounds;
           // a wide sphere within the wide reach).
           if (rebuilt) {
             walls_.choose_candidates = true;
             walls_.candidate_reach = config_.skin;
             walls_.wide = neighbors_.wide();
             walls_.wide_reach = neighbors_.wide_reach();
           }
         }});
  share_->add_contact_stages(g, k, config_.container.has_value(), overlaps_, data());

  const bool body = static_cast<bool>(k.body_forces);
  std::vector<std::string> gather_out{"contact_forces", "deepest_overlap"};
  if (!body) gather_out.push_back("forces");
  g.add({"gather", {"pair_contacts"}, {"wall_contacts"}, gather_out, [this, &out, gather = k.gather] {
           gather();
           out.deepest_overlap = overlaps_.deepest();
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
  const SceneKernels k = select_kernels(config_, {particles_, pairs_, walls_, n_owned_, true});
  graph_->add({"initial_integrate", {}, {}, {"positions"}, k.first_half});
  add_force_stages(*graph_, k, products_);
  graph_->add(
      {"final_integrate", {"forces"}, {"rolling_torques"}, {"velocities", "step_totals"}, [this, half = k.second_half] {
         MoveReference predicted = predicted_build_;
         if (predicted.x) predicted.moved = share_->predicted_moves_into(pairs_);
         products_.totals = half(predicted, kinetic_each_step_);
       }});
  graph_->compile();

  // The setup's forces leave the springs where they are: the same stages, kernels that
  // do not advance the history.
  const SceneKernels hold = select_kernels(config_, {particles_, pairs_, walls_, n_owned_, false});
  add_force_stages(*force_graph_, hold, products_);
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
  if (ThreadTeam* team = step_team()) {
    TeamScope scope(team);
    force_graph_->run_in_order();
  } else {
    force_graph_->run();
  }
  set_up_ = true;
  max_overlap_ = share_->max(products_.deepest_overlap);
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
    share_->step_begins();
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
    StepTotals& totals = products_.totals;
    share_->agree_step(totals, products_.deepest_overlap);
    max_overlap_ = products_.deepest_overlap;
    // The kinetic energy of this step, for whoever asks before the next (relax, the log).
    if (kinetic_each_step_)
      kinetic_ = {step_, totals.kinetic, totals.mobile};
    else
      kinetic_.step = -1;  // summed on demand
    check_sound(totals.ok);
    energy_.work += half_dt * (energy_.last_power + totals.power);
    energy_.work_gravity += half_dt * (energy_.last_gravity + totals.gravity_power);
    energy_.work_drag += half_dt * (energy_.last_drag + totals.drag_power);
    energy_.last_power = totals.power, energy_.last_gravity = totals.gravity_power;
    energy_.last_drag = totals.drag_power;
  }
}

double Simulation::elastic_energy() const { return share_->sum(springs_.total(view())); }

// Each rank books its own particles' work; the run's ledger has the sums (one reduction).
EnergyLedger Simulation::ledger_over_ranks() const {
  EnergyLedger l = energy_;
  double v[] = {l.work,         l.work_gravity, l.work_drag,       l.inserted_kinetic, l.last_power,
                l.last_gravity, l.last_drag,    l.removed_kinetic, l.removed_elastic};
  share_->sum(v, 9);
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
  return share_->sum(sum).value();
}

double Simulation::kinetic_energy_per_particle() const {
  int64_t n = 0;
  if (kinetic_.step == step_) {
    n = kinetic_.mobile;
  } else {
    for (size_t k = 0; k < n_owned_; ++k) n += !particles_.is_frozen(k);
    n = share_->sum(n);
  }
  return n == 0 ? 0.0 : kinetic_energy() / static_cast<double>(n);
}

std::vector<ContactRecord> Simulation::contacts() const { return contact_records(view()); }

RunObservables Simulation::observables() const {
  LocalObservables o = local_observables(view());
  o.max_v2 = share_->max(o.max_v2);
  o.pile_top = share_->max(o.pile_top);
  o.mobile = share_->sum(o.mobile);
  o.contact_ends = share_->sum(o.contact_ends);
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
