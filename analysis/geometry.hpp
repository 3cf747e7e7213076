#pragma once
// Exact volumes of a sphere cut by horizontal planes and by coaxial cylinders, for
// packing-fraction profiles without centre counting.

namespace granpack::analysis {

// Volume of the ball of radius a centred at height zc between the planes z1 < z2.
double sphere_slab_volume(double a, double zc, double z1, double z2);

// Area of the intersection of a disk of radius s whose centre lies at distance rho from
// the origin with the disk of radius r about the origin (closed form).
double disk_disk_area(double s, double rho, double r);

// Volume of the ball of radius a centred at horizontal distance rho from the z axis and
// height zc that lies inside the cylinder of radius r about the axis and between z1 and
// z2: integral over z of disk_disk_area, by 48-point Gauss-Legendre on each of two
// halves (the integrand is smooth but for square-root end behaviour; the error is below
// 1e-7 of the sphere volume, checked against Monte Carlo in the tests).
double sphere_cylinder_volume(double a, double rho, double zc, double r, double z1, double z2);

}  // namespace granpack::analysis
