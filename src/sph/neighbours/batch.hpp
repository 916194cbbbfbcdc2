#pragma once
// The unit in which the loops hand neighbours to a vectorised physics term.
#include <array>
#include <cstddef>
#include <cstdint>

namespace sph {

// A target's neighbours handed to a physics term in one piece, structure of arrays, so that the
// term's loop over them vectorises (no branches on the neighbour search inside it, unit-stride
// access to the distances). Holds up to `capacity`; a target with more gets several batches.
template <int D>
struct NeighbourBatch {
  static constexpr std::size_t capacity = 256;
  std::size_t n = 0;
  alignas(64) std::array<std::uint32_t, capacity> j;       // neighbour indices
  alignas(64) std::array<std::array<double, capacity>, D> dx;  // x_i - x_j, by component
  alignas(64) std::array<double, capacity> r2;             // |x_i - x_j|^2, 0 < r2 < radius^2
};

}  // namespace sph
