#pragma once
// Prescribed boundary motion and wave absorption, for wave tanks.
#include <cmath>
#include <numbers>

namespace sph {

// A piston wavemaker moving along `axis`: X(t) = (S / 2) r(t) sin(omega t), omega = 2 pi / T,
// with the ramp r(t) = (1 - cos(pi t / T_r)) / 2 for t < T_r and 1 after, so the piston starts at
// rest with zero acceleration (no impulsive start). S is the full stroke of linear wavemaker
// theory (Dean & Dalrymple 1991, Water Wave Mechanics, ch. 6). Velocity and acceleration are the
// exact derivatives.
struct PistonMotion {
  int axis = 0;
  double stroke = 0.0, period = 1.0, ramp = 0.0;
  double face = 0.0;  // the face's position along `axis` at rest (X = 0)
  bool active() const { return stroke != 0.0; }

  double displacement(double t) const { return derivative(t, 0); }
  double velocity(double t) const { return derivative(t, 1); }
  double acceleration(double t) const { return derivative(t, 2); }

 private:
  // The n-th time derivative of X (n = 0, 1, 2): product rule on r(t) sin(omega t).
  double derivative(double t, int n) const {
    if (t <= 0.0) return 0.0;
    const double w = 2.0 * std::numbers::pi / period, s = std::sin(w * t), c = std::cos(w * t);
    double r = 1.0, r1 = 0.0, r2 = 0.0;
    if (t < ramp) {
      const double q = std::numbers::pi / ramp;
      r = 0.5 * (1.0 - std::cos(q * t));
      r1 = 0.5 * q * std::sin(q * t);
      r2 = 0.5 * q * q * std::cos(q * t);
    }
    const double a = 0.5 * stroke;
    if (n == 0) return a * r * s;
    if (n == 1) return a * (r1 * s + r * w * c);
    return a * (r2 * s + 2.0 * r1 * w * c - r * w * w * s);
  }
};

// Linear wavemaker theory for a piston in water of depth d (Biesel & Suquet 1951; Dean &
// Dalrymple 1991, ch. 6): H / S = 2 (cosh 2kd - 1) / (sinh 2kd + 2kd).
inline double piston_height_over_stroke(double k, double depth) {
  const double q = 2.0 * k * depth;
  return 2.0 * (std::cosh(q) - 1.0) / (std::sinh(q) + q);
}

// The wavenumber of the linear dispersion relation omega^2 = g k tanh(k d) (Dean & Dalrymple
// 1991, ch. 4), by Newton's method from the deep-water guess.
inline double dispersion_wavenumber(double omega, double g, double depth) {
  double k = omega * omega / g;
  for (int it = 0; it < 60; ++it) {
    const double t = std::tanh(k * depth);
    const double f = g * k * t - omega * omega;
    const double df = g * t + g * k * depth * (1.0 - t * t);
    const double dk = f / df;
    k -= dk;
    if (std::abs(dk) < 1e-14 * k) break;
  }
  return k;
}

// An absorbing (damping) zone from `start` to `end` along `axis`: velocities relax as
// dv/dt = -beta s^2 v with s = (x - start) / (end - start) clamped to [0, 1], the quadratic
// damping zone of DualSPHysics (Altomare et al. 2017, Coastal Eng. 127, 37; its
// velocity reduction 1 - dt beta s^2 is this equation's explicit step).
struct Absorber {
  int axis = 0;
  double start = 0.0, end = 0.0, strength = 0.0;  // strength: beta (1/time)
  bool active() const { return strength > 0.0 && end != start; }
  double rate(double x) const {
    double s = (x - start) / (end - start);
    if (s <= 0.0) return 0.0;
    if (s > 1.0) s = 1.0;
    return strength * s * s;
  }
};

}  // namespace sph
