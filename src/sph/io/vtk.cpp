#include "sph/io/vtk.hpp"

#include <fmt/format.h>

#include <cstring>
#include <stdexcept>

#include "sph/io/files.hpp"

namespace sph::io {

namespace {
template <class T>
std::string raw_block(const T* data, std::size_t count) {
  // Appended raw data: a UInt64 byte count, then the bytes (little-endian host).
  const std::uint64_t nbytes = count * sizeof(T);
  std::string out(sizeof(nbytes) + nbytes, '\0');
  std::memcpy(out.data(), &nbytes, sizeof(nbytes));
  if (nbytes) std::memcpy(out.data() + sizeof(nbytes), data, nbytes);
  return out;
}
}  // namespace

void VtuPoints::add(std::string name, const std::vector<double>& v, int components) {
  if (v.size() != points_.size() * static_cast<std::size_t>(components))
    throw std::invalid_argument(
        fmt::format("VTK array {}: {} values for {} points", name, v.size(), points_.size()));
  arrays_.push_back({std::move(name), "Float64", components, raw_block(v.data(), v.size())});
}
void VtuPoints::add(std::string name, const std::vector<std::int64_t>& v) {
  arrays_.push_back({std::move(name), "Int64", 1, raw_block(v.data(), v.size())});
}
void VtuPoints::add(std::string name, const std::vector<std::int32_t>& v) {
  arrays_.push_back({std::move(name), "Int32", 1, raw_block(v.data(), v.size())});
}
void VtuPoints::add(std::string name, const std::vector<std::int8_t>& v) {
  arrays_.push_back({std::move(name), "Int8", 1, raw_block(v.data(), v.size())});
}

void VtuPoints::write(const std::filesystem::path& file) const {
  const std::size_t n = points_.size();
  std::vector<std::int64_t> connectivity(n), offsets(n);
  for (std::size_t i = 0; i < n; ++i)
    connectivity[i] = static_cast<std::int64_t>(i), offsets[i] = static_cast<std::int64_t>(i + 1);
  const std::vector<std::uint8_t> types(n, 1);  // VTK_VERTEX

  std::string header, data;
  auto entry = [&](const std::string& attrs, std::string block) {
    header += fmt::format("        <DataArray {} format=\"appended\" offset=\"{}\"/>\n", attrs,
                          data.size());
    data += block;
  };
  header +=
      "<?xml version=\"1.0\"?>\n"
      "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" "
      "header_type=\"UInt64\">\n  <UnstructuredGrid>\n";
  header += fmt::format("    <Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">\n", n, n);
  header += "      <PointData>\n";
  for (const auto& a : arrays_)
    entry(fmt::format("type=\"{}\" Name=\"{}\" NumberOfComponents=\"{}\"", a.type, a.name,
                      a.components),
          a.bytes);
  header += "      </PointData>\n      <Points>\n";
  entry("type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\"",
        raw_block(points_.data()->data(), 3 * n));
  header += "      </Points>\n      <Cells>\n";
  entry("type=\"Int64\" Name=\"connectivity\"", raw_block(connectivity.data(), n));
  entry("type=\"Int64\" Name=\"offsets\"", raw_block(offsets.data(), n));
  entry("type=\"UInt8\" Name=\"types\"", raw_block(types.data(), n));
  header +=
      "      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n  <AppendedData encoding=\"raw\">\n   "
      "_";
  std::string content = std::move(header);
  content += data;
  content += "\n  </AppendedData>\n</VTKFile>\n";
  write_atomic(file, content);
}

void PvdCollection::add(double time, const std::string& relative_file) {
  entries_.emplace_back(time, relative_file);
  std::string s =
      "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" "
      "byte_order=\"LittleEndian\">\n  <Collection>\n";
  for (const auto& [t, f] : entries_)
    s += fmt::format("    <DataSet timestep=\"{:.17g}\" group=\"\" part=\"0\" file=\"{}\"/>\n", t,
                     f);
  s += "  </Collection>\n</VTKFile>\n";
  write_atomic(file_, s);
}

}  // namespace sph::io
