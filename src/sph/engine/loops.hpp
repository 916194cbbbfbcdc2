#pragma once
// How the loops run, kept apart from what one interaction does (the physics). A physics term is a
// small struct with `begin(i)`, `pair(acc, i, j, dx, r2)` and `finish(i, acc)`; `pair_pass` runs it
// over every particle and its neighbours. Each particle gathers its own sum (no scatter, no
// atomics), so the result is the same bit for bit on any number of threads. A future CUDA or MPI
// back end replaces these few functions, not the physics.
#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "sph/core/vec.hpp"
#include "sph/neighbours/batch.hpp"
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

// An interaction that takes its neighbours in batches: `pairs(acc, i, batch)` instead of one
// `pair` call per neighbour. The batch never holds i itself.
template <class T, int D>
concept BatchPairInteraction =
    PairInteraction<T> && requires(T t, std::size_t i, typename T::Acc acc,
                                   const NeighbourBatch<D>& b) { t.pairs(acc, i, b); };

// Runs `interaction` for each particle in `targets` (indices, best in cell order so that
// neighbouring particles are processed close together in time) with all its neighbours within
// `radius`, the particle itself included at r = 0 (batch interactions: excluded).
template <int D, PairInteraction I, class Index>
void pair_pass(const CellList<D>& cells, std::span<const Vec<D>> x, double radius, I& interaction,
               std::span<const Index> targets) {
  if constexpr (BatchPairInteraction<I, D>) {
    const double r2max = radius * radius;
    SortedPositions<D> sorted{{}, cells.order().data()};
    for (int k = 0; k < D; ++k) sorted.x[k] = cells.sorted(k).data();
    parallel_for(targets.size(), [&](std::size_t s) {
      const std::size_t i = targets[s];
      auto acc = interaction.begin(i);
      NeighbourBatch<D> b;
      constexpr std::size_t cap = NeighbourBatch<D>::capacity;
      cells.for_each_run(x[i], radius, [&](std::uint32_t begin, std::uint32_t end) {
        while (begin < end) {
          if (b.n == cap) interaction.pairs(acc, i, b), b.n = 0;
          const auto take =
              static_cast<std::uint32_t>(std::min<std::size_t>(end - begin, cap - b.n));
          append_within(b, x[i], sorted, begin, begin + take, static_cast<std::uint32_t>(i),
                        r2max);
          begin += take;
        }
      });
      if (b.n > 0) interaction.pairs(acc, i, b);
      interaction.finish(i, acc);
    });
  } else {
    parallel_for(targets.size(), [&](std::size_t s) {
      const std::size_t i = targets[s];
      auto acc = interaction.begin(i);
      cells.for_each_neighbour(x[i], radius, [&](std::size_t j, const Vec<D>& dx, double r2) {
        interaction.pair(acc, i, j, dx, r2);
      });
      interaction.finish(i, acc);
    });
  }
}

// The same over every particle of the cell list, in cell order.
template <int D, PairInteraction I>
void pair_pass(const CellList<D>& cells, std::span<const Vec<D>> x, double radius, I& interaction) {
  pair_pass<D>(cells, x, radius, interaction, cells.order());
}

}  // namespace sph
