#pragma once
// Solid walls of fixed particles whose pressure is extrapolated from the fluid (Adami, Hu & Adams
// 2012, JCP 231, 7057, eqs. 22-28). For each wall particle w, over its fluid neighbours f:
//   p_w = (sum_f p_f W_wf + (g - a_w) . sum_f rho_f x_wf W_wf) / sum_f W_wf      (eq. 27)
//   rho_w from the inverse Tait equation of p_w                                  (eq. 28)
//   v_w (no-slip) = 2 u_w - sum_f v_f W_wf / sum_f W_wf                          (eqs. 22-23)
//   v_w (free-slip) = vbar - 2 ((vbar - u_w) . n) n, vbar = sum_f v_f W_wf / sum_f W_wf,
//     n the wall's normal (WallShape): a mirror ghost's velocity, normal 2 u_w - vbar, tangential
//     vbar (Colagrossi & Landrini 2003, JCP 191, 448), so that the viscous terms resist the
//     approach to the wall but not the slip along it
// A wall particle with no fluid near keeps p = 0 and rho = rho0.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "sph/core/particles.hpp"
#include "sph/eos/eos.hpp"
#include "sph/kernels/kernels.hpp"
#include "sph/neighbours/batch.hpp"

namespace sph {

// The walls' shape, for the free-slip walls' normals: the tank's inner box [0, tank] (walls
// outside it; along a periodic axis none), solid boxes and spheres inside it, and a piston that
// faces +x. The normal is the scene's geometry, not the fluid's whereabouts: a normal from the
// fluid near a wall tilts at a front or a contact line, and the mirror then turns part of the
// slip into drag (twice no-slip's on the leading particle of a sliding front).
template <int D>
struct WallShape {
  struct Ball {
    Vec<D> c;
    double r = 0.0;
    Vec<D> period{};  // along a periodic axis, the period (the sphere wraps across the sides)
    // x less the centre, across a periodic side where that is nearer.
    Vec<D> offset(const Vec<D>& x) const {
      Vec<D> d = x - c;
      for (int k = 0; k < D; ++k)
        if (period[k] > 0.0) d[k] -= period[k] * std::round(d[k] / period[k]);
      return d;
    }
  };
  Vec<D> tank{};                                 // infinite along a periodic axis
  bool open_top = false;                         // no wall above the tank's top (the last axis)
  std::vector<std::pair<Vec<D>, Vec<D>>> boxes;  // lo, hi
  std::vector<Ball> balls;
  bool empty() const { return tank == Vec<D>{}; }
  // What solid holds the point x deeper than `depth` (outside the tank's inner box along an axis
  // it bounds, in a box, in a ball): "the tank's wall", "obstacle N", "obstacle sphere N", or ""
  // for none.
  std::string solid_at(const Vec<D>& x, double depth) const {
    for (int k = 0; k < D; ++k)
      if (std::isfinite(tank[k]) &&
          (x[k] < -depth || (x[k] > tank[k] + depth && !(open_top && k == D - 1))))
        return "the tank's wall";
    for (std::size_t b = 0; b < boxes.size(); ++b) {
      bool in = true;
      for (int k = 0; k < D; ++k)
        in &= x[k] > boxes[b].first[k] + depth && x[k] < boxes[b].second[k] - depth;
      if (in) return fmt::format("obstacle {}", b + 1);
    }
    for (std::size_t b = 0; b < balls.size(); ++b) {
      if (norm(balls[b].offset(x)) < balls[b].r - depth)
        return fmt::format("obstacle sphere {}", b + 1);
    }
    return "";
  }
  // The unit normal into the fluid at the wall particle x (a moving one: the piston's), or zero
  // where the shape gives none.
  Vec<D> normal(const Vec<D>& x, bool moving) const {
    Vec<D> n{};
    if (moving) {
      n[0] = 1.0;
      return n;
    }
    // Outside the tank's box, x_k < 0 or x_k >= tank_k as the lattice places walls: towards
    // its nearest point (at an edge or corner, the diagonal).
    for (int k = 0; k < D; ++k)
      n[k] = x[k] < 0.0 ? -x[k] : x[k] >= tank[k] ? tank[k] - x[k] - 1e-12 * tank[k] : 0.0;
    if (norm2(n) > 0.0) return n * (1.0 / norm(n));
    for (const Ball& b : balls) {
      const Vec<D> d = b.offset(x);
      if (norm2(d) < b.r * b.r && norm2(d) > 0.0) return d * (1.0 / norm(d));
    }
    // Inside a box: out through its nearest open face (not one on the tank's wall); the
    // faces equally near (an edge, a corner) together.
    for (const auto& [lo, hi] : boxes) {
      bool inside = true;
      for (int k = 0; k < D; ++k) inside &= lo[k] <= x[k] && x[k] < hi[k];
      if (!inside) continue;
      double best = std::numeric_limits<double>::infinity();
      const double tie = 1e-9 * norm(hi - lo);
      auto face = [&](double d, int k, double sign) {
        if (d < best - tie) n = {}, best = d;
        if (d <= best + tie) n[k] += sign;
      };
      for (int k = 0; k < D; ++k) {
        if (lo[k] > 0.0) face(x[k] - lo[k], k, -1.0);
        if (hi[k] < tank[k]) face(hi[k] - x[k], k, 1.0);
      }
      return norm2(n) > 0.0 ? n * (1.0 / norm(n)) : Vec<D>{};
    }
    return {};
  }
};

template <int D, SmoothingKernel K>
struct WallPressure {
  ParticleSet<D>& ps;
  K kernel;
  double h;
  Tait eos;
  Vec<D> gravity;

  struct Acc {
    double w = 0.0, pw = 0.0;
    Vec<D> rho_x{}, vw{};
  };
  std::span<const std::int32_t> neighbour_class;  // per particle: < 0 for a wall, else >= 0
  std::span<Vec<D>> v_wall{};    // out, for the viscous terms: v_w above (empty: not needed)
  Vec<D> moving_acceleration{};  // a_w of the moving walls (kind 2): the scene's prescribed motion
  // True where the pass's batches hold fluid neighbours only (pair_pass with skip_walls): the
  // class is then not read. The sums are the same either way (a wall adds W = 0).
  bool fluid_neighbours_only = false;
  bool free_slip = false;  // v_wall the mirror image's velocity, not the no-slip one
  // The free-slip normals' shape (null or empty: along sum_f rho_f x_wf W_wf, the fluid's side).
  const WallShape<D>* shape = nullptr;

  Acc begin(std::size_t) const { return {}; }
  // One vectorisable loop over the batch; wall neighbours count with W = 0.
  void pairs(Acc& acc, std::size_t, const NeighbourBatch<D>& b) const {
    const bool v = !v_wall.empty();
    if (fluid_neighbours_only)
      v ? pairs_impl<true, true>(acc, b) : pairs_impl<false, true>(acc, b);
    else
      v ? pairs_impl<true, false>(acc, b) : pairs_impl<false, false>(acc, b);
  }
  template <bool Velocity, bool FluidOnly>
  void pairs_impl(Acc& acc, const NeighbourBatch<D>& b) const {
    const std::int32_t* __restrict cls = neighbour_class.data();
    const double* __restrict p = ps.p.data();
    const double* __restrict rho = ps.rho.data();
    const Vec<D>* __restrict v = ps.v.data();
    const std::uint32_t* __restrict bj = b.j.data();
    const double* __restrict br2 = b.r2.data();
    const double* __restrict bdx[D];
    for (int c = 0; c < D; ++c) bdx[c] = b.dx[c].data();
    double w = 0.0, pw = 0.0, rx0 = 0.0, rx1 = 0.0, rx2 = 0.0, v0 = 0.0, v1 = 0.0, v2 = 0.0;
    const std::size_t count = b.n;
#pragma omp simd reduction(+ : w, pw, rx0, rx1, rx2, v0, v1, v2)
    for (std::size_t k = 0; k < count; ++k) {
      const std::uint32_t j = bj[k];
      const double W = FluidOnly || cls[j] >= 0 ? kernel.value(std::sqrt(br2[k]), h) : 0.0;
      w += W;
      pw += p[j] * W;
      const double rW = rho[j] * W;
      rx0 += bdx[0][k] * rW;
      if constexpr (D > 1) rx1 += bdx[1][k] * rW;
      if constexpr (D > 2) rx2 += bdx[2][k] * rW;
      if constexpr (Velocity) {
        v0 += v[j][0] * W;
        if constexpr (D > 1) v1 += v[j][1] * W;
        if constexpr (D > 2) v2 += v[j][2] * W;
      }
    }
    acc.w += w, acc.pw += pw;
    const double rx[3] = {rx0, rx1, rx2}, vs[3] = {v0, v1, v2};
    for (int c = 0; c < D; ++c) acc.rho_x[c] += rx[c], acc.vw[c] += vs[c];
  }
  void finish(std::size_t i, const Acc& acc) const {
    if (acc.w <= 0.0) {
      ps.p[i] = 0.0, ps.rho[i] = eos.rho0;
      if (!v_wall.empty()) v_wall[i] = ps.v[i];
    } else {
      // a_w: the wall's prescribed acceleration (zero for fixed walls).
      const bool moving = ps.kind[i] == static_cast<std::int8_t>(ParticleKind::moving_wall);
      const Vec<D> aw = moving ? moving_acceleration : Vec<D>{};
      ps.p[i] = (acc.pw + dot(gravity - aw, acc.rho_x)) / acc.w;
      ps.rho[i] = eos.density(ps.p[i]);
      if (!v_wall.empty()) {
        const Vec<D> vbar = acc.vw * (1.0 / acc.w);
        if (free_slip) {
          // The normal from the shape, else along rho_x (towards the wall); none: vbar itself.
          Vec<D> n = shape && !shape->empty() ? shape->normal(ps.x[i], moving) : Vec<D>{};
          if (norm2(n) == 0.0) n = acc.rho_x;
          const double n2 = norm2(n);
          const double vn = n2 > 0.0 ? dot(vbar - ps.v[i], n) / n2 : 0.0;
          v_wall[i] = vbar - n * (2.0 * vn);
        } else {
          v_wall[i] = ps.v[i] * 2.0 - vbar;
        }
      }
    }
    ps.cs[i] = eos.sound_speed(ps.rho[i]);
  }
};

}  // namespace sph
