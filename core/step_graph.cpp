#include "core/step_graph.hpp"

#include <algorithm>
#include <map>
#include <stdexcept>

#include <tbb/task_arena.h>

#include "core/tick_clock.hpp"

namespace granpack {

void StepGraph::add(Stage stage) {
  stages_.push_back(std::move(stage));
  graph_.reset();
}

void StepGraph::compile() {
  std::map<std::string, std::vector<size_t>> producers;
  for (size_t s = 0; s < stages_.size(); ++s)
    for (const auto& p : stages_[s].produces) producers[p].push_back(s);

  predecessors_.assign(stages_.size(), {});
  for (size_t s = 0; s < stages_.size(); ++s) {
    auto link = [&](const std::string& need, bool required) {
      auto it = producers.find(need);
      if (it == producers.end()) {
        if (required)
          throw std::logic_error("step graph: stage '" + stages_[s].name + "' needs '" + need +
                                 "', which no stage produces");
        return;
      }
      for (size_t p : it->second)
        if (p != s) predecessors_[s].push_back(p);
    };
    for (const auto& n : stages_[s].needs) link(n, true);
    for (const auto& n : stages_[s].optional_needs) link(n, false);
    auto& pred = predecessors_[s];
    std::sort(pred.begin(), pred.end());
    pred.erase(std::unique(pred.begin(), pred.end()), pred.end());
  }

  // Kahn's algorithm; ties broken by name so the listed order is reproducible.
  std::vector<int> indegree(stages_.size(), 0);
  std::vector<std::vector<size_t>> successors(stages_.size());
  for (size_t s = 0; s < stages_.size(); ++s)
    for (size_t p : predecessors_[s]) {
      ++indegree[s];
      successors[p].push_back(s);
    }
  std::map<std::string, size_t> ready;
  for (size_t s = 0; s < stages_.size(); ++s)
    if (indegree[s] == 0) ready.emplace(stages_[s].name, s);
  order_names_.clear();
  sequence_.clear();
  while (!ready.empty()) {
    size_t s = ready.begin()->second;
    ready.erase(ready.begin());
    order_names_.push_back(stages_[s].name);
    sequence_.push_back(s);
    for (size_t t : successors[s])
      if (--indegree[t] == 0) ready.emplace(stages_[t].name, t);
  }
  if (order_names_.size() != stages_.size())
    throw std::logic_error("step graph: the stages' dependencies form a cycle");

  graph_ = std::make_unique<tbb::flow::graph>();
  start_ = std::make_unique<tbb::flow::broadcast_node<tbb::flow::continue_msg>>(*graph_);
  nodes_.clear();
  ticks_.assign(stages_.size(), 0);
  for (size_t s = 0; s < stages_.size(); ++s) {
    auto* fn = &stages_[s].run;
    uint64_t* ticks = &ticks_[s];
    nodes_.push_back(std::make_unique<tbb::flow::continue_node<tbb::flow::continue_msg>>(
        *graph_, [fn, ticks](const tbb::flow::continue_msg&) {
          const uint64_t t0 = TickClock::now();
          (*fn)();
          *ticks += TickClock::now() - t0;
        }));
  }
  for (size_t s = 0; s < stages_.size(); ++s) {
    if (predecessors_[s].empty()) tbb::flow::make_edge(*start_, *nodes_[s]);
    for (size_t p : predecessors_[s]) tbb::flow::make_edge(*nodes_[p], *nodes_[s]);
  }
}

std::vector<std::pair<std::string, double>> StepGraph::stage_seconds() const {
  std::vector<std::pair<std::string, double>> out;
  for (size_t s = 0; s < stages_.size(); ++s)
    out.emplace_back(stages_[s].name, s < ticks_.size() ? TickClock::seconds(ticks_[s]) : 0.0);
  return out;
}

void StepGraph::run() {
  if (!graph_) compile();
  // On one thread the graph could overlap nothing: the stages run in their topological
  // order without its task traffic (a few microseconds a step, a large share of a step
  // of a small pack). Any topological order gives the same results, since stages that
  // are not ordered share no data.
  if (tbb::this_task_arena::max_concurrency() == 1) {
    run_in_order();
    return;
  }
  start_->try_put(tbb::flow::continue_msg());
  graph_->wait_for_all();
}

void StepGraph::run_in_order() {
  if (!graph_) compile();
  // One clock read per stage: each stage's end is the next one's start.
  uint64_t from = TickClock::now();
  for (size_t s : sequence_) {
    stages_[s].run();
    const uint64_t to = TickClock::now();
    ticks_[s] += to - from;
    from = to;
  }
}

}  // namespace granpack
