#pragma once
// A time step as a declared set of stages. Each stage names the data it needs and the
// data it produces; the execution order follows from those declarations (a stage runs
// after every producer of what it needs), never from the order of registration.
// Stages that do not depend on each other run concurrently in a TBB flow graph.
#include <tbb/flow_graph.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace granpack {

struct Stage {
  std::string name;
  std::vector<std::string> needs;           // must be produced by some stage
  std::vector<std::string> optional_needs;  // ordered after its producers when present
  std::vector<std::string> produces;
  std::function<void()> run;
};

class StepGraph {
 public:
  StepGraph() = default;
  StepGraph(const StepGraph&) = delete;
  StepGraph& operator=(const StepGraph&) = delete;

  void add(Stage stage);
  // Resolves dependencies; throws std::logic_error on a missing producer or a cycle.
  void compile();
  // Runs every stage once, respecting the dependencies (on one thread: in order()).
  void run();
  // Runs every stage once on the calling thread, in order() (the stages' own loops may
  // still use a thread team: Simulation's steps on a ThreadTeam).
  void run_in_order();
  // Stage names in a valid sequential order (the topological order).
  const std::vector<std::string>& order() const { return order_names_; }
  bool empty() const { return stages_.empty(); }
  // Wall-clock seconds spent in each stage since compile(), by name.
  std::vector<std::pair<std::string, double>> stage_seconds() const;

 private:
  std::vector<Stage> stages_;
  std::vector<std::vector<size_t>> predecessors_;
  std::vector<std::string> order_names_;
  std::vector<size_t> sequence_;  // the stages' indices in order()
  std::unique_ptr<tbb::flow::graph> graph_;
  std::unique_ptr<tbb::flow::broadcast_node<tbb::flow::continue_msg>> start_;
  std::vector<std::unique_ptr<tbb::flow::continue_node<tbb::flow::continue_msg>>> nodes_;
  std::vector<uint64_t> ticks_;  // TickClock ticks spent in each stage
};

}  // namespace granpack
