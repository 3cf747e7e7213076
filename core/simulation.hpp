#pragma once
// A simulation of one rank: the particles, the scene (contact law, walls, body forces),
// the pair list and the step graph assembled for exactly the features the scene has.
#include <tbb/task_arena.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/contact_record.hpp"
#include "core/container.hpp"
#include "core/contact_law.hpp"
#include "core/domain.hpp"
#include "core/kernels.hpp"
#include "core/neighbor.hpp"
#include "core/scene_config.hpp"
#include "core/scene_kernels.hpp"
#include "core/observables.hpp"
#include "core/particles.hpp"
#include "core/run_share.hpp"
#include "core/step_graph.hpp"
#include "core/thread_team.hpp"

namespace granpack {

// Energy bookkeeping since the particles were loaded or the campaign began: the work of
// all forces integrated by the trapezoidal rule over the steps, with gravity's and
// drag's shares, and the kinetic energy brought by inserted particles. It does not act
// on the dynamics.
struct EnergyLedger {
  double kinetic_start = 0.0, elastic_start = 0.0;
  double work = 0.0, work_gravity = 0.0, work_drag = 0.0;
  double inserted_kinetic = 0.0;
  double last_power = 0.0, last_gravity = 0.0, last_drag = 0.0;
  bool started = false;
  // What particles took with them when they were removed (a discharge): their kinetic
  // energy, and the springs of the contacts they left (none, when they fell free).
  double removed_kinetic = 0.0, removed_elastic = 0.0;
};

// The energy balance of SPEC.md section 6: work of gravity and insertion (plus the energy
// at the start) = kinetic + elastic + dissipated; the residual is the integration error.
// What explains a log line's figures (a plateau of the kinetic energy, a slow phase):
// over all ranks; collective under MPI.
struct RunObservables {
  double max_speed = 0.0;     // largest |v| of a mobile particle
  double coordination = 0.0;  // mean contacts (particles and walls) per mobile particle
  double pile_top = 0.0;      // highest sphere top among the particles at rest (|v| < 0.1)
};

struct EnergyBalance {
  double kinetic, elastic, gravity_work, inserted_kinetic, initial, removed;
  double dissipated_contacts, dissipated_drag;
  double residual, relative_residual;
};

// Everything that determines the future of a run, copied at a step boundary: what a
// checkpoint holds. Restoring it continues the run to the bit.
struct SimulationState {
  ParticleStore particles;  // in storage order
  PairList pairs;
  WallContacts walls;
  std::vector<Vec3> positions_at_build;
  int64_t step = 0;
  double drag = 0.0;
  double max_overlap = 0.0;
  bool set_up = false;
  EnergyLedger energy;
};

class Simulation {
 public:
  // domain: the MPI decomposition (null: this process holds every particle).
  Simulation(SceneConfig config, ParticleStore particles, Domain* domain = nullptr);
  Simulation(const Simulation&) = delete;
  Simulation& operator=(const Simulation&) = delete;

  const SceneConfig& config() const { return config_; }
  // The local particles: the owned ones [0, owned_count()), then ghosts.
  const ParticleStore& particles() const { return particles_; }
  size_t owned_count() const { return n_owned_; }
  bool parallel() const { return share_->parallel(); }
  Domain* domain() const { return domain_; }
  // Over all ranks.
  int64_t global_particle_count() const;
  int64_t global_max_id() const;
  // Every rank's owned particles with zlo <= z < zhi (for insertion), on every rank.
  ParticleStore particles_between(double zlo, double zhi) const;
  // After the particles were changed from outside (their features may have changed).
  void particles_changed();

  const PairList& pairs() const {
    pairs_.settle_results();
    return pairs_;
  }
  const WallContacts& walls() const { return walls_; }
  // The walls of the container (2: side and base; 3 with a hopper's cone), 2 without one.
  size_t wall_count() const { return config_.container ? config_.container->wall_count() : 2; }
  // Opens or closes the container's outlet (a discharge): the walls' kernel changes.
  void set_outlet_open(bool open);
  long neighbor_rebuilds() const { return neighbors_.rebuild_count(); }
  // Of those, the rebuilds made to rebalance the ranks (BalanceCheck); 0 in one process.
  long balance_rebuilds() const { return share_->balance_rebuilds(); }

  // Removes the mobile particles whose centre is below z_cut (those that left through an
  // outlet), between steps; the energy ledger keeps what they take. Collective under
  // MPI. Returns how many left (over all ranks).
  int64_t remove_particles_below(double z_cut);

  // Append particles at rest or moving, not touching anything: their force is the body
  // force, so the next half kick is exact without a separate force evaluation.
  void insert(const std::vector<ParticleStore::NewParticle>& added);

  // Replaces every particle (a load); the pair list and its history start afresh.
  void replace_particles(ParticleStore particles);
  // Sets the tangential history of the current contacts from records (a loaded snapshot):
  // pairs by id, walls by particle id.
  void restore_contact_history(const std::vector<ContactRecord>& records);

  // Stokes drag coefficient; changing it reassembles the step graph.
  void set_drag(double b);
  // Whether each step sums the kinetic energy as it integrates (a relax asks for it every
  // step; other phases only at their log lines). Off, kinetic_energy() sums on demand:
  // the exact sum gives the same bits either way. Under MPI the sum each step travels with
  // the step's agreement, and the on-demand one is a collective: every caller under MPI
  // is one (the log line, the energy balance; the progress lines leave it out there).
  void set_kinetic_each_step(bool on) { kinetic_each_step_ = on; }

  // Force evaluation that does not advance time and leaves the history unchanged.
  void setup();
  // Advance n steps. Throws InstabilityError when the state is no longer sound.
  void step(int64_t n = 1);

  // The exact state of this process (one rank), or under MPI the whole run's state
  // gathered on rank 0 in id order (other ranks get an empty one); collective then.
  SimulationState capture() const;
  // Restores a state. Under MPI every rank calls it: rank 0 with the state read from the
  // checkpoint, the others with an empty state of the same step; the next step's rebuild
  // distributes the particles. A state without positions_at_build (written on several
  // ranks) is rebuilt at the next step, which does not change the trajectory.
  void restore(SimulationState state);
  // The state in id order with only the touching pairs, as a run on several ranks writes
  // it (needs a domain; on one rank it is the same data in another order).
  SimulationState capture_canonical() const { return gathered_state(gather_in_id_order(*domain_, view())); }

  int64_t step_count() const { return step_; }
  double time() const { return static_cast<double>(step_) * config_.dt; }
  // Whether the contacts and forces are those of the present particles: set up, and no
  // particle taken in since the last evaluation (an insertion joins the lists at the next
  // step's rebuild; a pour ends right after its last one). Collective under MPI: only
  // rank 0 takes the newcomers in.
  bool forces_current() const;

  double kinetic_energy() const;  // translational + rotational, deterministic sum
  double kinetic_energy_per_particle() const;
  double max_overlap() const { return max_overlap_; }  // of the last force evaluation, over d
  double elastic_energy() const;                       // springs of the current contacts
  EnergyBalance energy_balance() const;
  std::vector<ContactRecord> contacts() const;  // sorted by (i, j)
  RunObservables observables() const;

  std::vector<std::string> stage_names() const { return graph_->order(); }
  // Seconds per stage of the step graph, accumulated over the graph's lifetime (it is
  // reassembled when the scene's features change) plus earlier graphs.
  std::vector<std::pair<std::string, double>> stage_seconds() const;
  size_t state_bytes() const { return particles_.bytes() + pairs_.bytes(); }

 private:
  // What the stages hand to the step loop, declared to the graph as their products
  // "step_totals" (the second half-kick) and "deepest_overlap" (the gather): written by
  // those stages, read by step() and setup() once the graph has run.
  struct StepProducts {
    StepTotals totals;
    double deepest_overlap = 0.0;
  };
  void build_graph();
  void add_force_stages(StepGraph& g, const SceneKernels& kernels, StepProducts& out);
  void check_sound(bool finite_and_inside) const;

  SceneConfig config_;
  ParticleStore particles_;
  PairList pairs_;
  WallContacts walls_;
  NeighborFinder neighbors_;
  std::unique_ptr<StepGraph> graph_;         // one full time step
  std::unique_ptr<StepGraph> force_graph_;   // force evaluation only (setup)
  std::unique_ptr<tbb::task_arena> serial_;  // one slot, for the steps of a small scene
  std::unique_ptr<ThreadTeam> team_;         // the steps' loops on several threads (step_team)
  ThreadTeam* step_team();
  SpringEnergy springs_;
  HistoryMask history_ = 0;  // the channels the scene's laws keep (declared_history)
  bool set_up_ = false;
  StepProducts products_;
  Domain* domain_ = nullptr;
  std::unique_ptr<RunShare> share_;  // the whole run, or this rank's slab of it
  size_t n_owned_ = 0;
  RankData data() { return {particles_, pairs_, walls_, neighbors_, n_owned_}; }
  void enable_histories();
  void book_removal(const std::vector<uint8_t>& leaving);
  // The rank's contacts for the observables (core/observables.hpp).
  // Every look at the contacts from outside the step goes through here (capture() too) or
  // pairs(): the pair results are settled first (PairList::results_in_copies).
  ContactView view() const {
    pairs_.settle_results();
    return {particles_, pairs_, walls_, config_.container, n_owned_};
  }
  void forget_step_agreement();
  EnergyLedger ledger_over_ranks() const;
  // The kinetic energy summed by the last step's integration (step -1: none), agreed over
  // the ranks with the step's other totals, so that relax needs no pass and no reduction.
  struct KineticSum {
    int64_t step = -1;
    ExactSum sum;
    int64_t mobile = 0;
  } kinetic_;
  bool kinetic_each_step_ = true;
  // The positions the end of a step predicts the next rebuild from (RunShare).
  MoveReference predicted_build_;
  SimulationState gathered_state(GatheredContacts g) const;
  EnergyLedger energy_;
  ContactOverlaps overlaps_;  // the contact stages', read by the gather
  double max_overlap_ = 0.0;
  int64_t step_ = 0;
  std::vector<std::pair<std::string, double>> retired_stage_seconds_;
};

// Largest time step that resolves the contact (dt <= t_c / 10), from the stiffest and
// lightest contact of the scene. For Hertz the stiffness is taken at overlap d, an upper
// bound for any contact that does not fail the overlap guard.
double largest_safe_timestep(const ContactParams& c, double lightest_mass);

}  // namespace granpack
