#include "protocols/progress_line.hpp"

#include <algorithm>
#include <sstream>

namespace granpack {

namespace {

long steps_per_second(const ProgressFigures& f) {
  return static_cast<long>(f.phase_steps / std::max(1e-9, f.phase_wall));
}

std::string phase_tag(const ProgressFigures& f) {
  std::ostringstream s;
  s << "[" << f.phase_index + 1 << "/" << f.phases << " " << f.label << "] step " << f.step;
  return s.str();
}

}  // namespace

std::string time_left_text(const ProgressFigures& f) {
  const double tau_done = f.phase_steps * f.timestep;
  if (!f.left || tau_done <= 0.0 || f.phase_wall <= 0.0) return "";
  std::ostringstream s;
  s << "~" << static_cast<long>(f.left->tau * f.phase_wall / tau_done) << " s left"
    << (f.left->guess ? " (a guess)" : "");
  return s.str();
}

std::string live_progress_line(const ProgressFigures& f) {
  std::ostringstream s;
  s << "\r" << phase_tag(f) << "  " << f.phase_progress << "  " << steps_per_second(f) << " steps/s";
  const std::string left = time_left_text(f);
  if (!left.empty()) s << "  " << left;
  s << "   ";
  return s.str();
}

std::string plain_progress_line(const ProgressFigures& f) {
  std::ostringstream s;
  s << "granpack: " << phase_tag(f) << ", t = " << f.time << " tau";
  if (!f.phase_progress.empty()) s << ", " << f.phase_progress;
  s << ", " << steps_per_second(f) << " steps/s, " << static_cast<long>(f.run_wall) << " s so far";
  const std::string left = time_left_text(f);
  if (!left.empty()) s << ", " << left;
  s << "\n";
  return s.str();
}

}  // namespace granpack
