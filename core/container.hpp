#pragma once
// The silo: a cylinder of radius R about the z axis with a flat base at z = 0, open at
// the top. A scene without walls has no Container at all.

namespace granpack {

struct Container {
  double radius = 10.0;
};

}  // namespace granpack
