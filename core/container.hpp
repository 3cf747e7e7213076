#pragma once
// The silo as geometry: a list of walls, each of which tells, for a sphere, whether and
// where it touches. The kernels, the elastic energy, the contact records and the
// soundness checks ask the walls instead of re-deriving the shapes, so that a new shape
// is a new wall type here. Today's silo: a cylinder of radius R about the z axis (the
// side wall) and a flat base at z = 0, open at the top. A scene without walls has no
// Container at all.
#include <cmath>
#include <cstddef>
#include <cstdint>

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

// The side wall: the cylinder of radius R about the z axis, touched from inside.
struct CylinderSide {
  double radius;
  static constexpr int64_t kId = kSideWallId;
  static constexpr const char* kName = "side";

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
  bool holds(const Vec3& x, double rad) const {
    return x.x * x.x + x.y * x.y < (radius + rad) * (radius + rad);
  }
};

// The base: the plane z = 0, touched from above.
struct FlatBase {
  static constexpr int64_t kId = kBaseId;
  static constexpr const char* kName = "base";

  bool touches(const Vec3& x, double rad) const { return x.z < rad; }
  WallTouch touch(const Vec3& x) const { return {Vec3{0.0, 0.0, x.z}, x.z * x.z, x.z}; }
  double gap(const Vec3& x) const { return x.z; }
  Vec3 point(const Vec3& x) const { return {x.x, x.y, 0.0}; }
  bool holds(const Vec3& x, double rad) const { return x.z > -rad; }
};

// The walls of a container, indexed 0..kWallCount-1 in the canonical order of the force
// sums and the contact records (side wall, then base).
constexpr size_t kWallCount = 2;

struct Container {
  double radius = 10.0;

  CylinderSide side() const { return {radius}; }
  FlatBase base() const { return {}; }
  // fn(wall, index) for every wall, in the canonical order.
  template <class Fn>
  void for_each_wall(Fn&& fn) const {
    fn(side(), size_t{0});
    fn(base(), size_t{1});
  }
  // Every wall holds the sphere (it has not left the container).
  bool holds(const Vec3& x, double rad) const { return side().holds(x, rad) && base().holds(x, rad); }
  // The index of the wall a contact record's partner id names, or kWallCount; and a
  // wall's name (checkpoint datasets). Both read the one list above.
  static size_t wall_index(int64_t id) {
    size_t found = kWallCount;
    Container{}.for_each_wall([&](const auto& wall, size_t w) {
      if (wall.kId == id) found = w;
    });
    return found;
  }
  static const char* wall_name(size_t index) {
    const char* name = "";
    Container{}.for_each_wall([&](const auto& wall, size_t w) {
      if (w == index) name = wall.kName;
    });
    return name;
  }
};

}  // namespace granpack
