#pragma once
// Spring-dashpot contact laws (SPEC.md section 2) as small value types with a pure
// evaluation: geometry, relative kinematics and the tangential history go in, the force
// and the updated history come out. The arithmetic follows the operation order of
// LAMMPS' gran/hooke/history and gran/hertz/history so that both codes round alike.
#include <algorithm>
#include <cmath>

#include "core/contact_history.hpp"
#include "core/vec3.hpp"

namespace granpack {

enum class LawKind { hooke, hertz };

struct ContactParams {
  LawKind law = LawKind::hooke;
  double kn = 2.0e5;
  double kt = 2.0e5 * 2.0 / 7.0;
  double gamma_n = 50.0;
  double gamma_t = 0.0;
  double mu = 0.5;
  double mu_wall = 0.5;
  // Rolling resistance (contact.rolling_friction; 0: none): the coefficient mu_r, the
  // rolling spring k_r and dashpot gamma_r of RollingResistance.
  double rolling_friction = 0.0;
  double rolling_stiffness = 0.0;
  double rolling_damping = 0.0;

  bool has_friction() const { return mu > 0.0 || mu_wall > 0.0; }
  bool has_rolling() const { return rolling_friction > 0.0; }
};

// One contact as the law sees it. For a wall, the partner is the wall's contact point:
// radsum = R_i, wsum = R_i w_i, vr = v_i, meff = m_i.
struct ContactInput {
  Vec3 del;             // r_i - r_j
  double rsq;           // |del|^2, below radsum^2
  double radsum;        // contact distance
  double scale_length;  // d of the Hertz factor sqrt(delta/d): mean diameter of the pair
  Vec3 vr;              // v_i - v_j
  Vec3 wsum;            // R_i w_i + R_j w_j
  double meff;
};

// Force on i (j receives the opposite) and n x F_t, from which both torques follow:
// T_i = -R_i (n x F_t), T_j = -R_j (n x F_t). The total comes first: it and n x F_t are
// what the force sum reads; the normal part is kept for snapshots.
struct ContactForce {
  Vec3 force;  // F_n + F_t
  Vec3 n_cross_ft;
  Vec3 fn;  // F_n
  Vec3 ft() const { return force - fn; }
};

struct HookeFactor {
  static double scale(double, double) { return 1.0; }
};
struct HertzFactor {
  static double scale(double overlap, double d) { return std::sqrt(overlap / d); }
};

// kFriction = false is the frictionless law: no history is read or written.
template <class Factor, bool kFriction>
class SpringDashpot {
 public:
  // The history it keeps per contact: the tangential spring, with friction.
  static constexpr HistoryMask kHistory = kFriction ? history_bit(kSliding) : 0;

  SpringDashpot(double kn, double kt, double gamma_n, double gamma_t, double mu)
      : kn_(kn), kt_(kt), gamma_n_(gamma_n), gamma_t_(gamma_t), mu_(mu) {}

  double mu() const { return mu_; }
  double kn() const { return kn_; }
  double kt() const { return kt_; }
  double gamma_n() const { return gamma_n_; }
  double gamma_t() const { return gamma_t_; }

  // shear: the elastic tangential displacement s, advanced by v_t dt when update_shear.
  ContactForce evaluate(const ContactInput& in, Vec3& shear, double dt, bool update_shear) const {
    const Vec3& del = in.del;
    const double r = std::sqrt(in.rsq);
    const double rinv = 1.0 / r;
    const double rsqinv = 1.0 / in.rsq;
    const double vnnr = dot(in.vr, del);
    const double damp = in.meff * gamma_n_ * vnnr * rsqinv;
    const double poly = Factor::scale(in.radsum - r, in.scale_length);
    const double ccel = (kn_ * (in.radsum - r) * rinv - damp) * poly;

    ContactForce out;
    out.fn = del * ccel;
    out.force = out.fn;
    if constexpr (!kFriction) {
      return out;
    } else {
      const Vec3 vn = del * (vnnr * rsqinv);
      const Vec3 vt = in.vr - vn;
      const Vec3 wr = in.wsum * rinv;
      const Vec3 vtr{vt.x - (del.z * wr.y - del.y * wr.z), vt.y - (del.x * wr.z - del.z * wr.x),
                     vt.z - (del.y * wr.x - del.x * wr.y)};
      if (update_shear) shear += vtr * dt;
      const double shrmag = norm(shear);
      // Keep s in the tangent plane (projection without rescaling, as LAMMPS does).
      if (update_shear) shear -= del * (dot(shear, del) * rsqinv);

      const double mg = in.meff * gamma_t_;
      Vec3 fs = -poly * (kt_ * shear + mg * vtr);
      const double fs_mag = norm(fs);
      const double fn_cap = mu_ * std::fabs(ccel * r);
      if (fs_mag > fn_cap) {
        if (shrmag != 0.0) {
          const double ratio = fn_cap / fs_mag;
          shear = ratio * (shear + (mg / kt_) * vtr) - (mg / kt_) * vtr;
          fs *= ratio;
        } else {
          fs = Vec3{};
        }
      }
      out.force = out.fn + fs;
      out.n_cross_ft = rinv * cross(del, fs);
      return out;
    }
  }

 private:
  double kn_, kt_, gamma_n_, gamma_t_, mu_;
};

// Rolling resistance: an elastic-plastic spring-dashpot on the relative rolling
// displacement (Ai et al. 2011, in the form of LAMMPS' granular "sds" rolling model). The
// rolling velocity v_r = R_eff (w_i - w_j) x n is integrated into the history xi (kept in
// the tangent plane); F_r = -k_r xi - m_eff gamma_r v_r, capped at mu_r |F_n| with the
// history rescaled as for sliding; the torque on i is R_eff n x F_r (j gets its opposite),
// at most mu_r R_eff |F_n|: a sphere rolling on a plane loses 0.7 m v^2 over the distance
// 0.7 v^2 / (mu_r g). k_r = 2.25 k_n mu_r^2 by default (Ai et al.'s rolling stiffness
// k_n R_eff^2 2.25 mu_r^2 as a torque per angle, over R_eff^2). A viscous twisting damper
// comes with it (below).
class RollingResistance {
 public:
  static constexpr HistoryMask kHistory = history_bit(kRolling);  // the rolling spring

  RollingResistance(double k, double gamma, double mu) : k_(k), gamma_(gamma), mu_(mu) {}

  // del = r_i - r_j (or from the wall's contact point), rsq = |del|^2, fn_mag = |F_n|.
  Vec3 torque(const Vec3& del, double rsq, double fn_mag, const Vec3& w_rel, double r_eff, double meff, Vec3& xi,
              double dt, bool update) const {
    const Vec3 n = del * (1.0 / std::sqrt(rsq));
    const Vec3 vr = r_eff * cross(w_rel, n);
    if (update) {
      xi += vr * dt;
      xi -= n * dot(xi, n);
    }
    const double mg = meff * gamma_;
    Vec3 fr = -(k_ * xi + mg * vr);
    const double cap = mu_ * fn_mag;
    const double mag = norm(fr);
    if (mag > cap) {
      if (norm2(xi) != 0.0) {
        const double ratio = cap / mag;
        xi = ratio * (xi + (mg / k_) * vr) - (mg / k_) * vr;
        fr *= ratio;
      } else {
        fr = Vec3{};
      }
    }
    // Twisting, the spin about the normal that neither sliding nor rolling resists: a
    // dashpot m_eff gamma_r R_eff^2 on the relative twist rate, capped at the same mu_r
    // R_eff |F_n| (without it a sphere spinning on the base about the vertical never stops).
    const double twist = dot(w_rel, n);
    const double damp = std::min(meff * gamma_ * r_eff * r_eff * std::fabs(twist), mu_ * r_eff * fn_mag);
    const Vec3 t_twist = n * (twist > 0.0 ? -damp : damp);
    return r_eff * cross(n, fr) + t_twist;
  }

 private:
  double k_, gamma_, mu_;
};

// The history channels a scene keeps: those its laws declare.
inline HistoryMask declared_history(const ContactParams& c) {
  using Sliding = SpringDashpot<HookeFactor, true>;
  using Frictionless = SpringDashpot<HookeFactor, false>;
  return (c.has_friction() ? Sliding::kHistory : Frictionless::kHistory) |
         (c.has_rolling() ? RollingResistance::kHistory : 0);
}

// Binary Hookean contact time and restitution for effective mass meff (SPEC.md 2).
inline double hooke_contact_time(double kn, double gamma_n, double meff) {
  const double w2 = kn / meff - gamma_n * gamma_n / 4.0;
  return w2 > 0.0 ? M_PI / std::sqrt(w2) : INFINITY;
}
inline double hooke_restitution(double kn, double gamma_n, double meff) {
  return std::exp(-gamma_n * hooke_contact_time(kn, gamma_n, meff) / 2.0);
}

}  // namespace granpack
