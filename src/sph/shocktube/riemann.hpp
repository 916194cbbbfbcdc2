#pragma once
// The exact solution of the Riemann problem for an ideal gas (Toro 2009, "Riemann Solvers and
// Numerical Methods for Fluid Dynamics", 3rd ed., ch. 4): two uniform states meeting at x0 at
// t = 0. The reference of the shock tube (Sod 1978, JCP 27, 1), against which `sph run` draws and
// `sph validate` measures the SPH solution.

#include <vector>

namespace sph::shocktube {

// A uniform state of the gas: density, pressure, velocity.
struct State {
  double rho = 1.0, p = 1.0, v = 0.0;
};

// The pressure and velocity between the two waves (the star region, Toro 2009, sec. 4.2).
struct StarRegion {
  double p = 0.0, v = 0.0;
};

// Toro 2009, sec. 4.3: p* by Newton-Raphson on f_L(p) + f_R(p) + (v_R - v_L) = 0 from the
// two-rarefaction guess, to a relative change below 1e-14. Throws std::domain_error when the
// states create a vacuum (the pressure positivity condition, Toro eq. 4.40, fails) or are not
// physical.
StarRegion star_region(const State& left, const State& right, double gamma);

// The speeds of the outermost waves: the left wave's leftmost edge (a shock, or a rarefaction's
// head) and the right wave's rightmost (Toro 2009, sec. 4.5).
struct WaveSpeeds {
  double left = 0.0, right = 0.0;
};
WaveSpeeds wave_speeds(const State& left, const State& right, double gamma);

// The solution at x, time t > 0 (Toro 2009, sec. 4.5: the sampling of the wave pattern by
// S = (x - x0) / t).
State sample(const State& left, const State& right, double gamma, double x0, double x, double t);

// The mean of |q(x_k) - q_k| over the reference points (x_k, q_k), q interpolated linearly
// between the particles (px ascending, values pq); points outside the particles' range take the
// nearest particle's value. The L1 norm of the error on the reference's grid.
double l1_difference(const std::vector<double>& px, const std::vector<double>& pq,
                     const std::vector<double>& ref_x, const std::vector<double>& ref_q);

}  // namespace sph::shocktube
