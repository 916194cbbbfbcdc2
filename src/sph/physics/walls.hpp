#pragma once
// Solid walls of fixed particles whose pressure is extrapolated from the fluid (Adami, Hu & Adams
// 2012, JCP 231, 7057, eqs. 22-28). For each wall particle w, over its fluid neighbours f:
//   p_w = (sum_f p_f W_wf + (g - a_w) . sum_f rho_f x_wf W_wf) / sum_f W_wf      (eq. 27)
//   rho_w from the inverse Tait equation of p_w                                  (eq. 28)
//   v_w (no-slip) = 2 u_w - sum_f v_f W_wf / sum_f W_wf                          (eqs. 22-23)
// A wall particle with no fluid near keeps p = 0 and rho = rho0.
#include <cmath>

#include "sph/core/particles.hpp"
#include "sph/eos/eos.hpp"
#include "sph/kernels/kernels.hpp"

namespace sph {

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
  Acc begin(std::size_t) const { return {}; }
  void pair(Acc& acc, std::size_t, std::size_t j, const Vec<D>& dx, double r2) const {
    if (ps.kind[j] != static_cast<std::int8_t>(ParticleKind::fluid)) return;
    const double W = kernel.value(std::sqrt(r2), h);
    acc.w += W;
    acc.pw += ps.p[j] * W;
    acc.rho_x += dx * (ps.rho[j] * W);
    acc.vw += ps.v[j] * W;
  }
  void finish(std::size_t i, const Acc& acc) const {
    if (acc.w <= 0.0) {
      ps.p[i] = 0.0, ps.rho[i] = eos.rho0, ps.v_wall[i] = ps.v[i];
    } else {
      // a_w: the wall's prescribed acceleration (zero for fixed walls), in its `a`.
      ps.p[i] = (acc.pw + dot(gravity - ps.a[i], acc.rho_x)) / acc.w;
      ps.rho[i] = eos.density(ps.p[i]);
      ps.v_wall[i] = ps.v[i] * 2.0 - acc.vw * (1.0 / acc.w);
    }
    ps.cs[i] = eos.sound_speed(ps.rho[i]);
  }
};

}  // namespace sph
