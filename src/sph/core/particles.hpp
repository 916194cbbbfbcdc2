#pragma once
// The particles of one simulation, stored as a structure of arrays: one contiguous array per field.
// Every field is listed once, in `for_each_field`, so reordering, snapshots and (later) restart
// and halo exchange handle all of them; a new field is added there and nowhere else.
#include <algorithm>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "sph/core/vec.hpp"

namespace sph {

// Wall particles (kind 1) are fixed; moving walls (kind 2) follow the scene's prescribed motion
// (a wavemaker). Both are walls to the physics: neighbours of the fluid, never integrated.
enum class ParticleKind : std::int8_t { fluid = 0, wall = 1, moving_wall = 2 };

template <int D>
struct ParticleSet {
  // State integrated in time.
  std::vector<Vec<D>> x;       // position
  std::vector<Vec<D>> v;       // velocity at the same time as x
  std::vector<Vec<D>> v_half;  // v_{n-1/2} of the leapfrog / v_{n+1/2} of kick-drift-kick
  std::vector<double> rho;     // density
  // Derived each step.
  std::vector<Vec<D>> a;                 // acceleration
  std::vector<double> drho;              // d rho / dt (continuity equation)
  std::vector<double> p;                 // pressure
  std::vector<double> cs;                // sound speed
  std::vector<std::int32_t> neighbours;  // neighbours inside the kernel support, self excluded
  // Constant per particle.
  std::vector<double> m;  // mass
  std::vector<std::int64_t> id;
  std::vector<std::int8_t> kind;
  std::vector<std::int8_t> phase;  // which fluid (multiphase scenes); 0 for one fluid and walls

  std::size_t size() const { return x.size(); }
  bool is_fluid(std::size_t i) const {
    return kind[i] == static_cast<std::int8_t>(ParticleKind::fluid);
  }

  template <class F>
  void for_each_field(F&& f) {
    fields(*this, f);
  }
  template <class F>
  void for_each_field(F&& f) const {
    fields(*this, f);
  }

  void resize(std::size_t n) {
    for_each_field([n](std::string_view, auto& field) { field.resize(n); });
  }
  // Room for n particles in every field, so that adding them one by one does not double the
  // arrays' capacity past what they need (at set-up, the peak of a run's memory).
  void reserve(std::size_t n) {
    for_each_field([n](std::string_view, auto& field) { field.reserve(n); });
  }

  // Reorders every field: afterwards particle k is the one that was at order[k].
  template <class Index>
  void permute(std::span<const Index> order) {
    // In place, cycle by cycle (no copy of a field: the re-sort is not the run's memory peak);
    // `done` marks the slots a cycle has filled, one bit per particle.
    std::vector<bool> done(order.size());
    for_each_field([&](std::string_view, auto& field) {
      std::fill(done.begin(), done.end(), false);
      for (std::size_t start = 0; start < order.size(); ++start) {
        if (done[start]) continue;
        auto held = field[start];
        std::size_t k = start;
        for (;;) {
          done[k] = true;
          const std::size_t from = order[k];
          if (from == start) {
            field[k] = held;
            break;
          }
          field[k] = field[from];
          k = from;
        }
      }
    });
  }

  // Appends one particle; derived fields start at zero.
  void add(const Vec<D>& pos, const Vec<D>& vel, double mass, double density,
           ParticleKind k = ParticleKind::fluid) {
    const std::size_t i = size();
    resize(i + 1);
    x[i] = pos, v[i] = vel, v_half[i] = vel, m[i] = mass, rho[i] = density;
    id[i] = static_cast<std::int64_t>(i), kind[i] = static_cast<std::int8_t>(k);
  }

 private:
  // The one list of fields, for const and non-const visits.
  template <class Self, class F>
  static void fields(Self& s, F& f) {
    f("x", s.x), f("v", s.v), f("v_half", s.v_half), f("rho", s.rho), f("a", s.a),
        f("drho", s.drho);
    f("p", s.p), f("cs", s.cs), f("neighbours", s.neighbours), f("m", s.m), f("id", s.id);
    f("kind", s.kind), f("phase", s.phase);
  }
};

}  // namespace sph
