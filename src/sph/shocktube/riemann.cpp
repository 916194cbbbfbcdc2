#include "sph/shocktube/riemann.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace sph::shocktube {

namespace {

double sound(const State& s, double gamma) {
  return std::sqrt(gamma * s.p / s.rho);
}

// f_K(p) and its derivative (Toro 2009, eqs. 4.6 and 4.7, and 4.37): a shock for p > p_K, a
// rarefaction otherwise.
void pressure_function(double p, const State& k, double gamma, double& f, double& df) {
  const double c = sound(k, gamma);
  if (p > k.p) {
    const double A = 2.0 / ((gamma + 1.0) * k.rho), B = (gamma - 1.0) / (gamma + 1.0) * k.p;
    const double q = std::sqrt(A / (p + B));
    f = (p - k.p) * q;
    df = q * (1.0 - 0.5 * (p - k.p) / (B + p));
  } else {
    const double ratio = p / k.p;
    f = 2.0 * c / (gamma - 1.0) * (std::pow(ratio, (gamma - 1.0) / (2.0 * gamma)) - 1.0);
    df = 1.0 / (k.rho * c) * std::pow(ratio, -(gamma + 1.0) / (2.0 * gamma));
  }
}

}  // namespace

StarRegion star_region(const State& L, const State& R, double gamma) {
  if (!(gamma > 1.0)) throw std::domain_error("the ideal gas needs gamma > 1");
  for (const State* s : {&L, &R})
    if (!(s->rho > 0.0 && s->p > 0.0 && std::isfinite(s->v)))
      throw std::domain_error("each state needs a density and a pressure above 0");
  const double cL = sound(L, gamma), cR = sound(R, gamma), dv = R.v - L.v;
  // Pressure positivity (Toro 2009, eq. 4.40): otherwise the waves leave a vacuum between them.
  if (2.0 * (cL + cR) / (gamma - 1.0) <= dv)
    throw std::domain_error("the states generate a vacuum: no star region");
  // The two-rarefaction approximation as the first guess (Toro 2009, eq. 4.46).
  const double z = (gamma - 1.0) / (2.0 * gamma);
  double p = std::pow(
      (cL + cR - 0.5 * (gamma - 1.0) * dv) / (cL / std::pow(L.p, z) + cR / std::pow(R.p, z)),
      1.0 / z);
  p = std::max(p, 1e-12 * std::min(L.p, R.p));
  for (int it = 0; it < 100; ++it) {
    double fL, dfL, fR, dfR;
    pressure_function(p, L, gamma, fL, dfL);
    pressure_function(p, R, gamma, fR, dfR);
    double next = p - (fL + fR + dv) / (dfL + dfR);
    if (next <= 0.0) next = 0.5 * p;  // Newton overshot below zero: halve instead
    const double change = 2.0 * std::abs(next - p) / (next + p);
    p = next;
    if (change < 1e-14) break;
  }
  double fL, dfL, fR, dfR;
  pressure_function(p, L, gamma, fL, dfL);
  pressure_function(p, R, gamma, fR, dfR);
  return {p, 0.5 * (L.v + R.v) + 0.5 * (fR - fL)};  // Toro 2009, eq. 4.9
}

WaveSpeeds wave_speeds(const State& L, const State& R, double gamma) {
  const StarRegion star = star_region(L, R, gamma);
  // A shock's speed (Toro 2009, eqs. 4.52 and 4.59), else the rarefaction's head (4.55, 4.62).
  auto outer = [&](const State& k, double sign) {
    const double c = sound(k, gamma), pr = star.p / k.p;
    return star.p > k.p ? k.v + sign * c *
                                    std::sqrt((gamma + 1.0) / (2.0 * gamma) * pr +
                                              (gamma - 1.0) / (2.0 * gamma))
                        : k.v + sign * c;
  };
  return {outer(L, -1.0), outer(R, 1.0)};
}

State sample(const State& L, const State& R, double gamma, double x0, double x, double t) {
  const StarRegion star = star_region(L, R, gamma);
  const double S = (x - x0) / t;
  const double g1 = (gamma - 1.0) / (gamma + 1.0), g2 = 2.0 / (gamma + 1.0);
  // The side of the contact the point is on, mirrored to the left-hand formulas (Toro 2009,
  // sec. 4.5: the right-hand ones are these with v -> -v, x -> -x).
  const bool left = S <= star.v;
  const State k = left ? L : State{R.rho, R.p, -R.v};
  const double s = left ? S : -S, vs = left ? star.v : -star.v;
  const double c = sound(k, gamma), pr = star.p / k.p;
  State out;
  if (star.p > k.p) {
    // Shock (Toro 2009, eqs. 4.50 to 4.52).
    const double speed =
        k.v - c * std::sqrt((gamma + 1.0) / (2.0 * gamma) * pr + (gamma - 1.0) / (2.0 * gamma));
    if (s <= speed)
      out = k;
    else
      out = {k.rho * (pr + g1) / (g1 * pr + 1.0), star.p, vs};
  } else {
    // Rarefaction (Toro 2009, eqs. 4.53 to 4.56): head, tail, and the fan between.
    const double c_star = c * std::pow(pr, (gamma - 1.0) / (2.0 * gamma));
    if (s <= k.v - c)
      out = k;
    else if (s >= vs - c_star)
      out = {k.rho * std::pow(pr, 1.0 / gamma), star.p, vs};
    else {
      const double base = g2 + g1 / c * (k.v - s);
      out = {k.rho * std::pow(base, 2.0 / (gamma - 1.0)), 0.0,
             g2 * (c + 0.5 * (gamma - 1.0) * k.v + s)};
      out.p = k.p * std::pow(base, 2.0 * gamma / (gamma - 1.0));
    }
  }
  if (!left) out.v = -out.v;
  return out;
}

double l1_difference(const std::vector<double>& px, const std::vector<double>& pq,
                     const std::vector<double>& ref_x, const std::vector<double>& ref_q) {
  if (px.empty() || px.size() != pq.size() || ref_x.size() != ref_q.size() || ref_x.empty())
    throw std::invalid_argument("l1_difference: empty or mismatched arrays");
  double sum = 0.0;
  for (std::size_t k = 0; k < ref_x.size(); ++k) {
    const double x = ref_x[k];
    const auto hi = std::lower_bound(px.begin(), px.end(), x) - px.begin();
    double q;
    if (hi == 0)
      q = pq.front();
    else if (hi == static_cast<std::ptrdiff_t>(px.size()))
      q = pq.back();
    else {
      const auto lo = hi - 1;
      const double w = (x - px[lo]) / (px[hi] - px[lo]);
      q = pq[lo] + w * (pq[hi] - pq[lo]);
    }
    sum += std::abs(q - ref_q[k]);
  }
  return sum / static_cast<double>(ref_x.size());
}

}  // namespace sph::shocktube
