#pragma once
// Tables of named entries (validation cases, bench cases): their names, and the entries a user
// picks by name, in the order given, each once; all of them when none is given.
#include <algorithm>
#include <stdexcept>
#include <string>
#include <vector>

namespace sph {

template <class T>
std::vector<std::string> names_of(const std::vector<T>& table) {
  std::vector<std::string> names;
  for (const auto& e : table) names.push_back(e.name);
  return names;
}

// Throws std::invalid_argument naming the unknown entry and listing the known ones.
template <class T>
std::vector<const T*> pick_by_name(const std::vector<T>& table,
                                   const std::vector<std::string>& names, const std::string& what) {
  std::vector<const T*> chosen;
  for (const auto& name : names) {
    const auto it =
        std::find_if(table.begin(), table.end(), [&](const T& e) { return e.name == name; });
    if (it == table.end()) {
      std::string known;
      for (const auto& n : names_of(table)) known += (known.empty() ? "" : ", ") + n;
      throw std::invalid_argument("unknown " + what + " '" + name + "'; known " + what +
                                  "s: " + known);
    }
    if (std::find(chosen.begin(), chosen.end(), &*it) == chosen.end()) chosen.push_back(&*it);
  }
  if (names.empty())
    for (const auto& e : table) chosen.push_back(&e);
  return chosen;
}

}  // namespace sph
