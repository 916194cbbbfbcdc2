#pragma once
// The one place the run-time dimension becomes a compile-time one.
#include <stdexcept>
#include <type_traits>

namespace sph {

template <class F>
decltype(auto) with_dimension(int d, F&& f) {
  switch (d) {
    case 1:
      return f(std::integral_constant<int, 1>{});
    case 2:
      return f(std::integral_constant<int, 2>{});
    case 3:
      return f(std::integral_constant<int, 3>{});
  }
  throw std::invalid_argument("dimension must be 1, 2 or 3");
}

}  // namespace sph
