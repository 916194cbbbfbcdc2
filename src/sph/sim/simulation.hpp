#pragma once
// One SPH simulation: the particles, the model (which physics), and the time stepping. Holds no
// global state, so several can live side by side (tests, relaxing two stars, later MPI ranks).
// The physics is in physics/ as pair interactions; the loops in engine/loops.hpp.
#include <cstdint>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include "sph/core/particles.hpp"
#include "sph/eos/eos.hpp"
#include "sph/kernels/kernels.hpp"
#include "sph/neighbours/cell_list.hpp"
#include "sph/physics/momentum.hpp"

namespace sph {

enum class DensityMethod { summation, continuity, fixed };
enum class IntegratorKind { leapfrog, kick_drift_kick, euler };

// The physics of one run, resolved from a scene.
template <int D>
struct Model {
  KernelVariant<D> kernel = CubicSpline<D>{};
  double h = 0.1;
  EosVariant eos = Polytropic{};
  DensityMethod density = DensityMethod::summation;
  ArtificialViscosity viscosity{};
  double damping = 0.0;  // nu in -nu v
  double lambda = 0.0;   // toy-star linear force -lambda (x - centre)
  Vec<D> centre{};
  Vec<D> gravity{};
};

// Time-step conditions, each as the step of Courant-like number 1 (coefficients applied by the
// caller): acoustic h / (c + 0.6 (alpha c + beta mu_max)) (Monaghan 1992, ARA&A 30, sec. 10),
// force sqrt(h / |a|max) (Monaghan 1992, sec. 10), damping 1 / nu.
struct StepConditions {
  double acoustic = 0.0, force = 0.0, damping = 0.0;
};

struct StepCoefficients {
  double acoustic = 0.3, force = 0.25, damping = 0.5;  // Monaghan 1992 sec. 10 values
  double limit(const StepConditions& c) const;
};

struct Energies {
  double kinetic = 0.0, potential = 0.0, internal = 0.0;
  double total() const { return kinetic + potential + internal; }
};

// A run that produced a non-finite or otherwise impossible value.
class InstabilityError : public std::runtime_error {
 public:
  InstabilityError(std::int64_t step, std::int64_t particle, std::string quantity, double value);
  std::int64_t step, particle;
  std::string quantity;
  double value;
};

template <int D>
class Simulation {
 public:
  Simulation(ParticleSet<D> particles, Model<D> model, IntegratorKind integrator);

  // Densities, pressures and accelerations of the initial state.
  void initialise();
  // Advances by dt. Throws InstabilityError when a value stops being finite.
  void step(double dt);

  StepConditions step_conditions() const;
  Energies energies() const;
  Vec<D> momentum() const;

  double time() const { return time_; }
  std::int64_t steps() const { return steps_; }
  const ParticleSet<D>& particles() const { return ps_; }
  ParticleSet<D>& particles() { return ps_; }
  const Model<D>& model() const { return model_; }
  IntegratorKind integrator() const { return integrator_; }
  // Particles are re-sorted in cell order every `steps` steps (0: never), before the density pass.
  void set_reorder_interval(std::int64_t steps) { reorder_every_ = steps; }
  double support_radius() const { return kernel_support(model_.kernel) * model_.h; }

 private:
  void compute_density();
  void apply_eos();
  void compute_forces(std::span<const Vec<D>> vel);
  void check_finite() const;

  ParticleSet<D> ps_;
  Model<D> model_;
  IntegratorKind integrator_;
  CellList<D> cells_;
  std::vector<double> mu_max_, rho_half_;
  std::vector<Vec<D>> v_eval_;
  double time_ = 0.0, dt_prev_ = 0.0;
  std::int64_t steps_ = 0;
  std::int64_t reorder_every_ = 20;
  bool initialised_ = false;
};

extern template class Simulation<1>;
extern template class Simulation<2>;
extern template class Simulation<3>;

}  // namespace sph
