#pragma once
// How the loops run, kept apart from what one interaction does (the physics). A physics term is a
// small struct with `begin(i)`, `pair(acc, i, j, dx, r2)` and `finish(i, acc)`; `pair_pass` runs it
// over every particle and its neighbours. Each particle gathers its own sum (no scatter, no
// atomics), so the result is the same bit for bit on any number of threads. A future CUDA or MPI
// back end replaces these few functions, not the physics.
#include <cstddef>
#include <span>

#include "sph/core/vec.hpp"
#include "sph/neighbours/cell_list.hpp"

namespace sph {

template <class F>
void parallel_for(std::size_t n, F&& f) {
  const auto count = static_cast<std::ptrdiff_t>(n);
#pragma omp parallel for schedule(static)
  for (std::ptrdiff_t i = 0; i < count; ++i) f(static_cast<std::size_t>(i));
}

template <class T>
concept PairInteraction = requires(T t, std::size_t i, typename T::Acc acc) {
  { t.begin(i) } -> std::same_as<typename T::Acc>;
  t.finish(i, acc);
};

// Runs `interaction` for each particle in `targets` (indices, best in cell order so that
// neighbouring particles are processed close together in time) with all its neighbours within
// `radius`, the particle itself included at r = 0.
template <int D, PairInteraction I, class Index>
void pair_pass(const CellList<D>& cells, std::span<const Vec<D>> x, double radius, I& interaction,
               std::span<const Index> targets) {
  parallel_for(targets.size(), [&](std::size_t s) {
    const std::size_t i = targets[s];
    auto acc = interaction.begin(i);
    cells.for_each_neighbour(x[i], radius, [&](std::size_t j, const Vec<D>& dx, double r2) {
      interaction.pair(acc, i, j, dx, r2);
    });
    interaction.finish(i, acc);
  });
}

// The same over every particle of the cell list, in cell order.
template <int D, PairInteraction I>
void pair_pass(const CellList<D>& cells, std::span<const Vec<D>> x, double radius, I& interaction) {
  pair_pass<D>(cells, x, radius, interaction, cells.order());
}

}  // namespace sph
