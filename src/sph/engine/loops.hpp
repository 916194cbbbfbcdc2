#pragma once
// How the loops run, kept apart from what one interaction does (the physics). A physics term is a
// small struct with `begin(i)`, `pairs(acc, i, batch)` and `finish(i, acc)`; `pair_pass` runs it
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

// The same for work that varies from item to item (a particle's neighbour count does): chunks of
// consecutive items handed out as threads free up. Each item still writes only its own results.
template <class F>
void parallel_for_balanced(std::size_t n, F&& f) {
  const auto count = static_cast<std::ptrdiff_t>(n);
#pragma omp parallel for schedule(dynamic, 128)
  for (std::ptrdiff_t i = 0; i < count; ++i) f(static_cast<std::size_t>(i));
}

// The smallest i < n for which pred(i) holds, or n: searched in parallel, and the same answer on
// any number of threads (a check that names the first offending particle by index).
template <class P>
std::size_t first_index_where(std::size_t n, P&& pred) {
  std::size_t first = n;
  const auto count = static_cast<std::ptrdiff_t>(n);
#pragma omp parallel for schedule(static) reduction(min : first)
  for (std::ptrdiff_t i = 0; i < count; ++i)
    if (pred(static_cast<std::size_t>(i))) first = std::min(first, static_cast<std::size_t>(i));
  return first;
}

// A physics term: `begin(i)` gives the target's accumulator, `pairs(acc, i, batch)` adds a batch
// of its neighbours (structure of arrays, the target itself never in it), `finish(i, acc)`
// writes the result. Each term writes `pairs` as one loop the compiler vectorises.
template <class T, int D>
concept PairInteraction = requires(T t, std::size_t i, typename T::Acc acc,
                                   const NeighbourBatch<D>& b) {
  { t.begin(i) } -> std::same_as<typename T::Acc>;
  t.pairs(acc, i, b);
};

// A term may also reduce over its targets (a largest or smallest value for the time step, say):
// it declares `Reduction`, a value type with `merge(const Reduction&)`, a member `total` of it,
// and `finish(i, acc, reduction)`. Each thread reduces into its own copy, merged into `total`
// once at the end; the merge must not depend on order (max, min), so results stay the same on
// any number of threads.
template <class T>
concept Reducing = requires(T t, typename T::Reduction r) {
  t.total.merge(r);
};

// Runs `interaction` for each particle in `targets` (indices, best in cell order so that
// neighbouring particles are processed close together in time) with all its neighbours within
// `radius`, the particle itself excluded. The neighbours of a target are gathered into batches
// by a branch-free (SIMD) filter over the cell list's candidates.
template <int D, class I, class Index>
requires PairInteraction<I, D>
void pair_pass(const CellList<D>& cells, std::span<const Vec<D>> x, double radius, I& interaction,
               std::span<const Index> targets) {
  const double r2max = radius * radius;
  SortedPositions<D> sorted{{}, cells.order().data()};
  for (int k = 0; k < D; ++k) sorted.x[k] = cells.sorted(k).data();
  auto target = [&](std::size_t s, auto&... reduction) {
    const std::size_t i = targets[s];
    auto acc = interaction.begin(i);
    NeighbourBatch<D> b;
    constexpr std::size_t cap = NeighbourBatch<D>::capacity;
    cells.for_each_run(x[i], radius, [&](std::uint32_t begin, std::uint32_t end) {
      while (begin < end) {
        if (b.n == cap) interaction.pairs(acc, i, b), b.n = 0;
        const auto take = static_cast<std::uint32_t>(std::min<std::size_t>(end - begin, cap - b.n));
        append_within(b, x[i], sorted, begin, begin + take, static_cast<std::uint32_t>(i), r2max);
        begin += take;
      }
    });
    if (b.n > 0) interaction.pairs(acc, i, b);
    interaction.finish(i, acc, reduction...);
  };
  if constexpr (Reducing<I>) {
    const auto count = static_cast<std::ptrdiff_t>(targets.size());
#pragma omp parallel
    {
      typename I::Reduction mine{};
#pragma omp for schedule(dynamic, 128) nowait
      for (std::ptrdiff_t s = 0; s < count; ++s) target(static_cast<std::size_t>(s), mine);
#pragma omp critical(sph_pair_pass_reduction)
      interaction.total.merge(mine);
    }
  } else {
    parallel_for_balanced(targets.size(), [&](std::size_t s) { target(s); });
  }
}

// The same over every particle of the cell list, in cell order.
template <int D, class I>
requires PairInteraction<I, D>
void pair_pass(const CellList<D>& cells, std::span<const Vec<D>> x, double radius, I& interaction) {
  pair_pass<D>(cells, x, radius, interaction, cells.order());
}

}  // namespace sph
