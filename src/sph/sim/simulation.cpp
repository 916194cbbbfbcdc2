#include "sph/sim/simulation.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "sph/engine/loops.hpp"
#include "sph/physics/density.hpp"

namespace sph {

double StepCoefficients::limit(const StepConditions& c) const {
  return std::min({acoustic * c.acoustic, force * c.force, damping * c.damping});
}

InstabilityError::InstabilityError(std::int64_t s, std::int64_t p, std::string q, double v)
    : std::runtime_error(fmt::format("unstable at step {}: particle {} has {} = {}", s, p, q, v)),
      step(s),
      particle(p),
      quantity(std::move(q)),
      value(v) {}

template <int D>
Simulation<D>::Simulation(ParticleSet<D> particles, Model<D> model, IntegratorKind integrator)
    : ps_(std::move(particles)), model_(std::move(model)), integrator_(integrator) {
  if (!(model_.h > 0.0)) throw std::invalid_argument("smoothing length h must be positive");
}

template <int D>
void Simulation<D>::compute_density() {
  cells_.build(ps_.x, support_radius());
  if (reorder_every_ > 0 && steps_ % reorder_every_ == 0) {
    // Store particles in cell order so that neighbours are close in memory too; every field moves
    // together (ParticleSet::for_each_field). Ids keep their identity.
    ps_.permute(cells_.order());
    cells_.build(ps_.x, support_radius());
  }
  if (model_.density != DensityMethod::summation) return;
  std::visit(
      [&](const auto& kernel) {
        DensitySummation<D, std::decay_t<decltype(kernel)>> pass{ps_, kernel, model_.h};
        pair_pass<D>(cells_, ps_.x, support_radius(), pass);
      },
      model_.kernel);
}

template <int D>
void Simulation<D>::apply_eos() {
  std::visit(
      [&](const auto& eos) {
        using E = std::decay_t<decltype(eos)>;
        parallel_for(ps_.size(), [&](std::size_t i) {
          if constexpr (std::is_same_v<E, FixedPressure>) {
            ps_.cs[i] = std::sqrt(std::max(ps_.p[i], 0.0) / ps_.rho[i]);
          } else {
            ps_.p[i] = eos.pressure(ps_.rho[i]);
            ps_.cs[i] = eos.sound_speed(ps_.rho[i]);
          }
        });
      },
      model_.eos);
}

template <int D>
void Simulation<D>::compute_forces(std::span<const Vec<D>> vel) {
  mu_max_.resize(ps_.size());
  std::visit(
      [&](const auto& kernel) {
        MomentumAndContinuity<D, std::decay_t<decltype(kernel)>> pass{
            ps_, vel, mu_max_, kernel, model_.h, model_.viscosity};
        pair_pass<D>(cells_, ps_.x, support_radius(), pass);
      },
      model_.kernel);
  // Body forces: damping -nu v (Mocz 2011, sec. 4), the toy star's -lambda x (Monaghan & Price
  // 2006, eq. 1), uniform gravity.
  const Model<D>& m = model_;
  parallel_for(ps_.size(), [&](std::size_t i) {
    ps_.a[i] += m.gravity - vel[i] * m.damping - (ps_.x[i] - m.centre) * m.lambda;
  });
}

template <int D>
void Simulation<D>::check_finite() const {
  for (std::size_t i = 0; i < ps_.size(); ++i) {
    for (int k = 0; k < D; ++k) {
      if (!std::isfinite(ps_.x[i][k]))
        throw InstabilityError(steps_, ps_.id[i], "position", ps_.x[i][k]);
      if (!std::isfinite(ps_.v[i][k]))
        throw InstabilityError(steps_, ps_.id[i], "velocity", ps_.v[i][k]);
      if (!std::isfinite(ps_.a[i][k]))
        throw InstabilityError(steps_, ps_.id[i], "acceleration", ps_.a[i][k]);
    }
    if (!std::isfinite(ps_.rho[i]) || ps_.rho[i] <= 0.0)
      throw InstabilityError(steps_, ps_.id[i], "density", ps_.rho[i]);
  }
}

template <int D>
void Simulation<D>::initialise() {
  compute_density();
  apply_eos();
  compute_forces(ps_.v);
  check_finite();
  initialised_ = true;
}

template <int D>
void Simulation<D>::step(double dt) {
  if (!initialised_) initialise();
  const std::size_t n = ps_.size();
  v_eval_.resize(n);
  switch (integrator_) {
    case IntegratorKind::leapfrog: {
      // The presentation's leapfrog (Mocz 2011, sec. 4.3): v_{n+1/2} = v_{n-1/2} + a_n dt,
      // x_{n+1} = x_n + v_{n+1/2} dt, forces with v_n = (v_{n-1/2} + v_{n+1/2}) / 2. The first kick
      // starts from v_{-1/2} = v_0 - a_0 dt / 2; a changing dt kicks by the mean of old and new dt.
      const double kick = steps_ == 0 ? dt : 0.5 * (dt_prev_ + dt);
      parallel_for(n, [&](std::size_t i) {
        const Vec<D> v_minus = steps_ == 0 ? ps_.v[i] - ps_.a[i] * (0.5 * dt) : ps_.v_half[i];
        ps_.v_half[i] = v_minus + ps_.a[i] * kick;
        v_eval_[i] = (v_minus + ps_.v_half[i]) * 0.5;
        ps_.x[i] += ps_.v_half[i] * dt;
        if (model_.density == DensityMethod::continuity) ps_.rho[i] += ps_.drho[i] * dt;
      });
      compute_density();
      apply_eos();
      compute_forces(v_eval_);
      // Velocity at t_{n+1}, the same time as x, for output and energies.
      parallel_for(n, [&](std::size_t i) { ps_.v[i] = ps_.v_half[i] + ps_.a[i] * (0.5 * dt); });
      break;
    }
    case IntegratorKind::kick_drift_kick: {
      // Kick-drift-kick (velocity Verlet; Springel 2005, MNRAS 364, 1105, sec. 5): half kick,
      // drift, forces at the new positions with the predicted v_{n+1}, half kick. With the
      // continuity equation the density is kicked the same way.
      const bool cont = model_.density == DensityMethod::continuity;
      rho_half_.resize(n);
      parallel_for(n, [&](std::size_t i) {
        ps_.v_half[i] = ps_.v[i] + ps_.a[i] * (0.5 * dt);
        v_eval_[i] = ps_.v_half[i] + ps_.a[i] * (0.5 * dt);
        ps_.x[i] += ps_.v_half[i] * dt;
        if (cont) {
          rho_half_[i] = ps_.rho[i] + ps_.drho[i] * (0.5 * dt);
          ps_.rho[i] += ps_.drho[i] * dt;
        }
      });
      compute_density();
      apply_eos();
      compute_forces(v_eval_);
      parallel_for(n, [&](std::size_t i) {
        ps_.v[i] = ps_.v_half[i] + ps_.a[i] * (0.5 * dt);
        if (cont) ps_.rho[i] = rho_half_[i] + ps_.drho[i] * (0.5 * dt);
      });
      if (cont) apply_eos();
      break;
    }
    case IntegratorKind::euler: {
      // The slides' single explicit step: v += a dt, then x += v dt (symplectic Euler).
      parallel_for(n, [&](std::size_t i) {
        ps_.v[i] += ps_.a[i] * dt;
        ps_.v_half[i] = ps_.v[i];
        ps_.x[i] += ps_.v[i] * dt;
        if (model_.density == DensityMethod::continuity) ps_.rho[i] += ps_.drho[i] * dt;
      });
      compute_density();
      apply_eos();
      compute_forces(ps_.v);
      break;
    }
  }
  time_ += dt;
  dt_prev_ = dt;
  ++steps_;
  check_finite();
}

template <int D>
StepConditions Simulation<D>::step_conditions() const {
  double cmax = 0.0, amax = 0.0, mumax = 0.0;
  for (std::size_t i = 0; i < ps_.size(); ++i) {
    cmax = std::max(cmax, ps_.cs[i]);
    amax = std::max(amax, norm(ps_.a[i]));
    if (i < mu_max_.size()) mumax = std::max(mumax, mu_max_[i]);
  }
  const double inf = std::numeric_limits<double>::infinity();
  const auto& av = model_.viscosity;
  const double signal = cmax + 0.6 * (av.alpha * cmax + av.beta * mumax);
  StepConditions c;
  c.acoustic = signal > 0.0 ? model_.h / signal : inf;
  c.force = amax > 0.0 ? std::sqrt(model_.h / amax) : inf;
  c.damping = model_.damping > 0.0 ? 1.0 / model_.damping : inf;
  return c;
}

template <int D>
Energies Simulation<D>::energies() const {
  Energies e;
  for (std::size_t i = 0; i < ps_.size(); ++i) {
    const double m = ps_.m[i];
    e.kinetic += 0.5 * m * norm2(ps_.v[i]);
    e.potential +=
        m * (0.5 * model_.lambda * norm2(ps_.x[i] - model_.centre) - dot(model_.gravity, ps_.x[i]));
    std::visit(
        [&](const auto& eos) {
          if constexpr (!std::is_same_v<std::decay_t<decltype(eos)>, FixedPressure>)
            e.internal += m * eos.internal_energy(ps_.rho[i]);
        },
        model_.eos);
  }
  return e;
}

template <int D>
Vec<D> Simulation<D>::momentum() const {
  Vec<D> p{};
  for (std::size_t i = 0; i < ps_.size(); ++i) p += ps_.v[i] * ps_.m[i];
  return p;
}

template class Simulation<1>;
template class Simulation<2>;
template class Simulation<3>;

}  // namespace sph
