#pragma once
// Equations of state: pressure and sound speed from density (and, for the ideal gas, the specific
// internal energy). Small value types visited once per pass, so the per-particle call inlines.
#include <algorithm>
#include <cmath>
#include <variant>

namespace sph {

// Polytrope P = k rho^(1 + 1/n) (Monaghan & Price 2006, MNRAS 365, 991, sec. 2; Mocz 2011, sec. 4).
struct Polytropic {
  double k = 0.1, n = 1.0;
  double gamma() const { return 1.0 + 1.0 / n; }
  double pressure(double rho) const { return k * std::pow(rho, gamma()); }
  // c^2 = dP/drho = gamma P / rho.
  double sound_speed(double rho) const {
    return std::sqrt(gamma() * k * std::pow(rho, gamma() - 1.0));
  }
  // Specific internal energy u = P / ((gamma - 1) rho) = n k rho^(1/n), whose sum with kinetic and
  // external potential energy the SPH equations conserve (Monaghan & Price 2006, sec. 2).
  double internal_energy(double rho) const { return n * k * std::pow(rho, 1.0 / n); }
};

// Tait / Cole equation p = B ((rho/rho0)^gamma - 1), B = c0^2 rho0 / gamma (Monaghan 1994,
// eq. 3.4; Batchelor 1967).
// A background pressure p_b may be added (closed, periodic flows such as Taylor-Green, where the
// pressure would otherwise go negative and particles clump: Morris et al. 1997, sec. 3;
// Adami, Hu & Adams 2013); it must be 0 with a free surface.
// x^n for a whole n in [0, 16] by repeated squaring (a few multiplications where std::pow cost 4 %
// of a dam break's step), else std::pow. Agrees with std::pow to a few units in the last place.
inline double power(double x, double n) {
  if (n >= 0.0 && n <= 16.0 && n == std::floor(n)) {
    auto k = static_cast<unsigned>(n);
    double r = 1.0;
    while (k) {
      if (k & 1u) r *= x;
      x *= x, k >>= 1u;
    }
    return r;
  }
  return std::pow(x, n);
}

struct Tait {
  double rho0 = 1000.0, c0 = 10.0, gamma = 7.0, background = 0.0;
  double B() const { return c0 * c0 * rho0 / gamma; }
  double pressure(double rho) const { return B() * (power(rho / rho0, gamma) - 1.0) + background; }
  // The density of a pressure (the inverse of `pressure`), kept above 0.
  double density(double p) const {
    return rho0 * std::pow(std::max((p - background) / B() + 1.0, 1e-3), 1.0 / gamma);
  }
  double sound_speed(double rho) const { return c0 * power(rho / rho0, 0.5 * (gamma - 1.0)); }
  // Elastic energy per unit mass of the weakly compressible fluid: int p/rho^2 drho.
  double internal_energy(double rho) const {
    const double r = rho / rho0;
    return B() / rho0 * (std::pow(r, gamma - 1.0) / (gamma - 1.0) + 1.0 / r) -
           B() / rho0 * (1.0 / (gamma - 1.0) + 1.0) + background / rho0 * (1.0 - 1.0 / r);
  }
};

// Ideal gas P = (gamma - 1) rho u, u the specific internal energy, which the energy equation
// evolves (Monaghan 1992, ARA&A 30, eqs. 2.23 and 4.1; Price 2012, JCP 231, 759, eq. 33): the gas
// dynamics of shocks (the shock tube: Sod 1978, JCP 27, 1). Not barotropic, so pressure takes u.
struct IdealGas {
  double gamma = 1.4;
  double pressure(double rho, double u) const { return (gamma - 1.0) * rho * u; }
  // Adiabatic sound speed c^2 = gamma P / rho = gamma (gamma - 1) u (0 for u <= 0).
  double sound_speed(double u) const { return std::sqrt(gamma * (gamma - 1.0) * std::max(u, 0.0)); }
  // u of a pressure and density (the initial state of a scene).
  double internal_energy(double rho, double p) const { return p / ((gamma - 1.0) * rho); }
};

// Pressure given per particle and held (the presentation's hand calculation). Sound speed is the
// isothermal estimate sqrt(P/rho), used only for the time-step estimate.
struct FixedPressure {};

using EosVariant = std::variant<Polytropic, Tait, FixedPressure, IdealGas>;

}  // namespace sph
