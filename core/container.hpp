#pragma once
// The silo as geometry: a list of walls, each of which tells, for a sphere, whether and
// where it touches. The kernels, the elastic energy, the contact records and the
// soundness checks ask the walls instead of re-deriving the shapes, so that a new shape
// is a new wall type here plus its entry in Container::visit_walls.
//
// The silos: a cylinder of radius R about the z axis (the side wall) standing on the
// plane z = 0 (the base), open at the top; optionally a hopper, a cone of half-angle
// theta (from the axis) below `cone_top` that narrows towards the base; and optionally a
// central outlet of diameter D in the base, closed by a plate until a discharge opens it.
// The interior is the intersection of convex regions (inside the cylinder, inside the
// cone, above the base), so a sphere in a corner touches each wall it overlaps, as with
// LAMMPS' planar walls. A scene without walls has no Container at all.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <tuple>

#include "core/contact_record.hpp"
#include "core/vec3.hpp"

namespace granpack {

// Where a sphere touches a wall, as the contact law takes it: the vector from the contact
// point on the wall to the centre and its square, and the signed distance of the centre
// from the wall (negative beyond it; the overlap is the radius less this gap).
struct WallTouch {
  Vec3 del;
  double rsq;
  double gap;
};

// The slots of the walls: the index of a wall's results and history, and the canonical
// order in which a particle sums its wall forces (side, base, cone).
constexpr size_t kSideSlot = 0, kBaseSlot = 1, kConeSlot = 2;
constexpr size_t kMaxWalls = 3;

// The side wall: the cylinder of radius R about the z axis, touched from inside.
struct CylinderSide {
  double radius;
  static constexpr int64_t kId = kSideWallId;
  static constexpr size_t kSlot = kSideSlot;

  // Decided on rho^2, no square root: most particles are far from the wall.
  bool touches(const Vec3& x, double rad) const {
    const double inner = radius - rad;
    return inner <= 0.0 || x.x * x.x + x.y * x.y > inner * inner;
  }
  WallTouch touch(const Vec3& x) const {
    const double rho = std::sqrt(x.x * x.x + x.y * x.y);
    const double gap = radius - rho;
    const Vec3 del{-gap / rho * x.x, -gap / rho * x.y, 0.0};
    return {del, norm2(del), gap};
  }
  // The distance of the centre from the wall (negative beyond it).
  double gap(const Vec3& x) const { return radius - std::hypot(x.x, x.y); }
  Vec3 point(const Vec3& x) const {
    const double rho = std::hypot(x.x, x.y);
    return {x.x * radius / rho, x.y * radius / rho, x.z};
  }
  // Not escaped: the centre less than one radius beyond the wall.
  bool holds(const Vec3& x, double rad) const { return x.x * x.x + x.y * x.y < (radius + rad) * (radius + rad); }
};

// The base: the plane z = 0, touched from above (an outlet closed by its plate is this).
struct FlatBase {
  static constexpr int64_t kId = kBaseId;
  static constexpr size_t kSlot = kBaseSlot;

  bool touches(const Vec3& x, double rad) const { return x.z < rad; }
  WallTouch touch(const Vec3& x) const { return {Vec3{0.0, 0.0, x.z}, x.z * x.z, x.z}; }
  double gap(const Vec3& x) const { return x.z; }
  Vec3 point(const Vec3& x) const { return {x.x, x.y, 0.0}; }
  bool holds(const Vec3& x, double rad) const { return x.z > -rad; }
};

// The base with its outlet open: the plane z = 0 less the disc rho < r_out. The nearest
// point of the wall is the foot on the plane over the solid part and the outlet's rim
// (the circle rho = r_out) over the hole, on either side of the plane: a sphere passing
// the outlet slides along the rim; one that has passed it falls free.
struct BaseWithOutlet {
  double outlet_radius;
  static constexpr int64_t kId = kBaseId;
  static constexpr size_t kSlot = kBaseSlot;

  bool over_plate(const Vec3& x) const { return x.x * x.x + x.y * x.y >= outlet_radius * outlet_radius; }
  bool touches(const Vec3& x, double rad) const {
    if (std::fabs(x.z) >= rad) return false;
    if (over_plate(x)) return true;
    const double d = outlet_radius - std::sqrt(x.x * x.x + x.y * x.y);
    return d < rad && d * d + x.z * x.z < rad * rad;
  }
  // Over the plate the distance is |z|: a sphere below it came through the outlet (one
  // pressed through from above would have failed the overlap guard long before).
  WallTouch touch(const Vec3& x) const {
    const Vec3 del = x - point(x);
    const double rsq = norm2(del);
    return {del, rsq, over_plate(x) ? std::fabs(x.z) : std::sqrt(rsq)};
  }
  double gap(const Vec3& x) const { return norm(x - point(x)); }
  Vec3 point(const Vec3& x) const {
    if (over_plate(x)) return {x.x, x.y, 0.0};
    const double rho = std::hypot(x.x, x.y);
    if (rho == 0.0) return {outlet_radius, 0.0, 0.0};  // on the axis: any point of the rim
    return {x.x * outlet_radius / rho, x.y * outlet_radius / rho, 0.0};
  }
  // Through the outlet is not out of the container: the discharge removes those below.
  bool holds(const Vec3&, double) const { return true; }
};

// The hopper's cone, touched from inside: radius r(z) = R + (z - z_top) tan(theta), the
// cylinder's radius at z_top, narrower below. Only above the base plane: a sphere that
// has passed the outlet falls free.
struct HopperCone {
  double radius, cone_top, cos_t, sin_t;  // theta: the half-angle from the axis
  static constexpr int64_t kId = kConeId;
  static constexpr size_t kSlot = kConeSlot;

  double cone_radius(double z) const { return radius + (z - cone_top) * (sin_t / cos_t); }
  // The signed distance from the cone's surface along its inward normal
  // n = (-cos theta e_rho, sin theta e_z).
  double gap_at(double rho, double z) const { return (cone_radius(z) - rho) * cos_t; }
  bool touches(const Vec3& x, double rad) const {
    if (x.z < 0.0 || x.z > cone_top + rad / sin_t) return false;
    const double rho2 = x.x * x.x + x.y * x.y;
    const double inner = cone_radius(x.z) - rad / cos_t;  // where the gap is rad
    return rho2 > 0.0 && (inner <= 0.0 || rho2 > inner * inner);
  }
  WallTouch touch(const Vec3& x) const {
    const double rho = std::sqrt(x.x * x.x + x.y * x.y);
    const double gap = gap_at(rho, x.z);
    const Vec3 del{-gap * cos_t / rho * x.x, -gap * cos_t / rho * x.y, gap * sin_t};
    return {del, norm2(del), gap};
  }
  double gap(const Vec3& x) const { return gap_at(std::sqrt(x.x * x.x + x.y * x.y), x.z); }  // as touch()
  Vec3 point(const Vec3& x) const {
    const Vec3 del = touch(x).del;
    return x - del;
  }
  bool holds(const Vec3& x, double rad) const { return x.z < 0.0 || gap(x) > -rad; }
};

// A container's walls as a compile-time list, so the wall loop stays one pass over the
// particles with the walls unrolled in it.
template <class... Walls>
struct WallSet {
  std::tuple<Walls...> walls;
  // fn(wall, slot) for every wall, in the canonical order.
  template <class Fn>
  void for_each_wall(Fn&& fn) const {
    std::apply([&](const auto&... w) { (fn(w, w.kSlot), ...); }, walls);
  }
  bool holds(const Vec3& x, double rad) const {
    return std::apply([&](const auto&... w) { return (w.holds(x, rad) && ...); }, walls);
  }
};

enum class ContainerShape { cylinder, hopper };

struct Container {
  double radius = 10.0;
  ContainerShape shape = ContainerShape::cylinder;
  double hopper_half_angle = 0.0;  // degrees from the axis (hopper only)
  double cone_top = 0.0;           // where the cone meets the cylinder (hopper only)
  double outlet_diameter = 0.0;    // 0: no outlet
  bool outlet_open = false;        // the plate removed (a discharge)

  bool is_hopper() const { return shape == ContainerShape::hopper; }
  size_t wall_count() const { return is_hopper() ? 3 : 2; }
  CylinderSide side() const { return {radius}; }
  HopperCone cone() const {
    const double t = hopper_half_angle * M_PI / 180.0;
    return {radius, cone_top, std::cos(t), std::sin(t)};
  }
  // The radius of the interior at height z (the cone's below cone_top).
  double radius_at(double z) const { return is_hopper() && z < cone_top ? cone().cone_radius(z) : radius; }

  // fn(walls) with the container's walls as a WallSet: the kernels are instantiated
  // once per kind of container.
  template <class Fn>
  [[gnu::always_inline]] decltype(auto) visit_walls(Fn&& fn) const {
    const bool open = outlet_open && outlet_diameter > 0.0;
    const BaseWithOutlet plate_off{0.5 * outlet_diameter};
    if (is_hopper()) {
      if (open) return fn(WallSet<CylinderSide, BaseWithOutlet, HopperCone>{{side(), plate_off, cone()}});
      return fn(WallSet<CylinderSide, FlatBase, HopperCone>{{side(), FlatBase{}, cone()}});
    }
    if (open) return fn(WallSet<CylinderSide, BaseWithOutlet>{{side(), plate_off}});
    return fn(WallSet<CylinderSide, FlatBase>{{side(), FlatBase{}}});
  }
  // fn(wall, slot) for every wall, in the canonical order.
  template <class Fn>
  void for_each_wall(Fn&& fn) const {
    visit_walls([&](const auto& walls) { walls.for_each_wall(fn); });
  }
  // Every wall holds the sphere (it has not left the container). Inlined into the second
  // half-kick's loop: called out of line, it cost that stage half its time again.
  [[gnu::always_inline]] bool holds(const Vec3& x, double rad) const {
    return visit_walls([&](const auto& walls) { return walls.holds(x, rad); });
  }
  // The slot of the wall a contact record's partner id names, or kMaxWalls; and a
  // wall's name (checkpoint datasets).
  static size_t wall_slot(int64_t id) {
    switch (id) {
      case kSideWallId:
        return kSideSlot;
      case kBaseId:
        return kBaseSlot;
      case kConeId:
        return kConeSlot;
      default:
        return kMaxWalls;
    }
  }
  static const char* wall_name(size_t slot) {
    static constexpr const char* kNames[kMaxWalls] = {"side", "base", "cone"};
    return slot < kMaxWalls ? kNames[slot] : "";
  }
};

}  // namespace granpack
