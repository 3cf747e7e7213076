// Work-precision study of the binary collision: error of the restitution coefficient and
// of the contact time against the analytic values, as dt and kn vary, with the run time
// each costs. Prints one line per case: kn dt steps_per_contact e err_e t_c err_tc seconds.
//   granpack-work-precision > collision.dat
#include <chrono>
#include <cmath>
#include <cstdio>

#include "core/simulation.hpp"

using namespace granpack;

int main() {
  std::printf("# kn dt steps_per_contact restitution rel_err_e contact_time rel_err_tc seconds\n");
  for (double kn : {2e3, 2e4, 2e5, 2e6, 2e7}) {
    ContactParams c;
    c.kn = kn;
    c.kt = 2.0 / 7.0 * kn;
    const double m = sphere_mass(1.0, 1.909859317), meff = 0.5 * m;
    const double tc = hooke_contact_time(kn, c.gamma_n, meff), e = hooke_restitution(kn, c.gamma_n, meff);
    for (double per_contact : {10.0, 20.0, 50.0, 100.0, 200.0, 500.0}) {
      const double dt = tc / per_contact;
      // Repeat short collisions so that each case runs long enough to be timed.
      const int repeats = 200;
      double restitution = 0, contact = 0;
      const auto t0 = std::chrono::steady_clock::now();
      for (int r = 0; r < repeats; ++r) {
        SceneConfig scene;
        scene.gravity = 0.0;
        scene.dt = dt;
        scene.contact = c;
        scene.max_overlap = 0.9;
        ParticleStore s;
        const double gap = 2 * dt;
        s.append({1, {-0.5 - gap, 0, 0}, {1, 0, 0}, {}, 1.0, m, false});
        s.append({2, {0.5 + gap, 0, 0}, {-1, 0, 0}, {}, 1.0, m, false});
        Simulation sim(scene, std::move(s));
        double t_start = -1, t_end = -1, prev = -2 * gap, prev_t = 0;
        while (t_end < 0) {
          sim.step();
          const auto& p = sim.particles();
          const double o = 1.0 - std::fabs(p.position[1].x - p.position[0].x), t = sim.time();
          if (prev <= 0 && o > 0) t_start = prev_t + (t - prev_t) * (-prev) / (o - prev);
          if (prev > 0 && o <= 0 && t_start >= 0) t_end = prev_t + (t - prev_t) * prev / (prev - o);
          prev = o, prev_t = t;
        }
        const auto& p = sim.particles();
        restitution = std::fabs(p.velocity[1].x - p.velocity[0].x) / 2.0;
        contact = t_end - t_start;
      }
      const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / repeats;
      std::printf("%g %.6g %g %.10f %.3e %.8g %.3e %.3e\n", kn, dt, per_contact, restitution,
                  std::fabs(restitution - e) / e, contact, std::fabs(contact - tc) / tc, sec);
    }
  }
  return 0;
}
