#include "core/h5io.hpp"

#include <zlib.h>

#include <cerrno>
#include <cstring>
#include <mutex>

#include "core/errors.hpp"
#include "core/fsync.hpp"

namespace granpack::h5 {

namespace {

// The error stack printer is per thread in a thread-safe HDF5: silence it on each call;
// failures are reported by the exceptions instead. Before the library's first call: no
// teardown at exit. A file whose last write failed (a full disk) cannot be closed, and
// HDF5's exit handler then crashes or loops on it; every file granpack keeps is closed
// explicitly (File::close) before it is renamed into place, so the teardown adds nothing.
void quiet_errors() {
  static const bool no_teardown = [] { return H5dont_atexit() >= 0; }();
  (void)no_teardown;
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
}

template <class T>
hid_t native_type();
template <>
hid_t native_type<double>() {
  return H5T_NATIVE_DOUBLE;
}
template <>
hid_t native_type<int64_t>() {
  return H5T_NATIVE_INT64;
}
template <>
hid_t native_type<uint8_t>() {
  return H5T_NATIVE_UINT8;
}
template <>
hid_t native_type<uint32_t>() {
  return H5T_NATIVE_UINT32;
}
template <>
hid_t native_type<int32_t>() {
  return H5T_NATIVE_INT32;
}

// Reading: the file is bad input. Writing: the run could not do its work (exit 1), and
// the system's reason says why (a full disk, most often).
[[noreturn]] void fail(const std::string& path, const std::string& what) { throw InputError(path + ": " + what); }
[[noreturn]] void fail_write(const std::string& path, const std::string& what) {
  throw RunError(with_system_reason(path + ": " + what));
}

}  // namespace

File File::create(const std::string& path) {
  quiet_errors();
  errno = 0;
  hid_t id = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  if (id < 0) fail_write(path, "cannot create the HDF5 file");
  return File(id, path);
}

File File::open_read(const std::string& path) {
  quiet_errors();
  hid_t id = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (id < 0) fail(path, "cannot open as an HDF5 file (missing, truncated or not HDF5)");
  return File(id, path);
}

File::~File() {
  if (id_ >= 0) H5Fclose(id_);  // after a failed write: let go of the file, quietly
}

void File::close() {
  if (id_ < 0) return;
  errno = 0;
  const herr_t st = H5Fclose(id_);
  id_ = -1;
  if (st < 0) fail_write(path_, "cannot close (its last data could not be written)");
}

void File::flush() {
  errno = 0;
  if (H5Fflush(id_, H5F_SCOPE_GLOBAL) < 0) fail_write(path_, "cannot flush");
}

template <class T>
void File::write(const std::string& name, const std::vector<T>& data, size_t cols) {
  hsize_t dims[2] = {static_cast<hsize_t>(cols == 0 ? 0 : data.size() / cols), static_cast<hsize_t>(cols)};
  errno = 0;
  hid_t space = H5Screate_simple(cols == 1 ? 1 : 2, dims, nullptr);
  hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
  H5Pset_create_intermediate_group(lcpl, 1);
  hid_t ds = H5Dcreate2(id_, name.c_str(), native_type<T>(), space, lcpl, H5P_DEFAULT, H5P_DEFAULT);
  H5Pclose(lcpl);
  herr_t st = ds < 0 ? -1 : H5Dwrite(ds, native_type<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data());
  if (ds >= 0) H5Dclose(ds);
  H5Sclose(space);
  if (st < 0) fail_write(path_, "cannot write dataset " + name);
  record(name, data.data(), data.size() * sizeof(T), dims[0], dims[1]);
}

void File::record(const std::string& key, const void* bytes, size_t size, uint64_t rows, uint64_t cols) const {
  uLong crc = crc32(0L, Z_NULL, 0);
  const uint64_t shape[2] = {rows, cols};
  crc = crc32(crc, reinterpret_cast<const Bytef*>(shape), sizeof shape);
  // zlib takes at most 4 GiB a call.
  const auto* p = static_cast<const Bytef*>(bytes);
  for (size_t done = 0; done < size;) {
    const size_t n = std::min<size_t>(size - done, 1u << 30);
    crc = crc32(crc, p + done, static_cast<uInt>(n));
    done += n;
  }
  digest_[key] = static_cast<uint32_t>(crc);
}

uint32_t File::content_digest(const std::string& exclude) const {
  uLong crc = crc32(0L, Z_NULL, 0);
  for (const auto& [key, value] : digest_) {
    if (key == "@" + exclude) continue;
    crc = crc32(crc, reinterpret_cast<const Bytef*>(key.c_str()), static_cast<uInt>(key.size() + 1));
    crc = crc32(crc, reinterpret_cast<const Bytef*>(&value), sizeof value);
  }
  return static_cast<uint32_t>(crc);
}

bool File::exists(const std::string& name) const {
  // Check each path component so that a missing group is not an error.
  size_t pos = 0;
  while ((pos = name.find('/', pos + 1)) != std::string::npos)
    if (H5Lexists(id_, name.substr(0, pos).c_str(), H5P_DEFAULT) <= 0) return false;
  return H5Lexists(id_, name.c_str(), H5P_DEFAULT) > 0;
}

template <class T>
std::vector<T> File::read(const std::string& name, size_t cols) const {
  if (!exists(name)) fail(path_, "has no dataset " + name);
  hid_t ds = H5Dopen2(id_, name.c_str(), H5P_DEFAULT);
  if (ds < 0) fail(path_, "cannot open dataset " + name);
  hid_t space = H5Dget_space(ds);
  const int rank = H5Sget_simple_extent_ndims(space);
  hsize_t dims[2] = {0, 1};
  H5Sget_simple_extent_dims(space, dims, nullptr);
  H5Sclose(space);
  const size_t expect_rank = cols == 1 ? 1 : 2;
  if (rank != static_cast<int>(expect_rank) || (rank == 2 && dims[1] != cols)) {
    H5Dclose(ds);
    fail(path_, "dataset " + name + " has the wrong shape (expected " +
                    (cols == 1 ? std::string("(N)") : "(N," + std::to_string(cols) + ")") + ")");
  }
  // A dataset cannot hold more data than its file: a damaged or hostile header that
  // declares more is refused before anything is allocated. (granpack writes no filters.)
  hsize_t file_bytes = 0;
  H5Fget_filesize(id_, &file_bytes);
  const double declared = static_cast<double>(dims[0]) * static_cast<double>(cols) * sizeof(T);
  if (declared > static_cast<double>(file_bytes)) {
    H5Dclose(ds);
    fail(path_, "dataset " + name + " declares " + std::to_string(static_cast<unsigned long long>(dims[0])) +
                    " rows, more than the file's " + std::to_string(static_cast<unsigned long long>(file_bytes)) +
                    " bytes can hold (damaged file?)");
  }
  std::vector<T> out(static_cast<size_t>(dims[0]) * cols);
  herr_t st = H5Dread(ds, native_type<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data());
  H5Dclose(ds);
  if (st < 0) fail(path_, "cannot read dataset " + name + " (damaged file?)");
  record(name, out.data(), out.size() * sizeof(T), dims[0], cols == 1 ? 1 : dims[1]);
  return out;
}

template void File::write<double>(const std::string&, const std::vector<double>&, size_t);
template void File::write<int64_t>(const std::string&, const std::vector<int64_t>&, size_t);
template void File::write<uint8_t>(const std::string&, const std::vector<uint8_t>&, size_t);
template void File::write<uint32_t>(const std::string&, const std::vector<uint32_t>&, size_t);
template void File::write<int32_t>(const std::string&, const std::vector<int32_t>&, size_t);
template std::vector<double> File::read<double>(const std::string&, size_t) const;
template std::vector<int64_t> File::read<int64_t>(const std::string&, size_t) const;
template std::vector<uint8_t> File::read<uint8_t>(const std::string&, size_t) const;
template std::vector<uint32_t> File::read<uint32_t>(const std::string&, size_t) const;
template std::vector<int32_t> File::read<int32_t>(const std::string&, size_t) const;

namespace {
void write_attr(const std::string& path, hid_t file, const std::string& name, hid_t type, const void* v) {
  errno = 0;
  if (H5Aexists(file, name.c_str()) > 0) H5Adelete(file, name.c_str());
  hid_t space = H5Screate(H5S_SCALAR);
  hid_t a = H5Acreate2(file, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT);
  herr_t st = a < 0 ? -1 : H5Awrite(a, type, v);
  if (a >= 0) H5Aclose(a);
  H5Sclose(space);
  if (st < 0) fail_write(path, "cannot write attribute " + name);
}
}  // namespace

void File::set_attr(const std::string& name, int64_t v) {
  write_attr(path_, id_, name, H5T_NATIVE_INT64, &v);
  record("@" + name, &v, sizeof v);
}
void File::set_attr(const std::string& name, double v) {
  write_attr(path_, id_, name, H5T_NATIVE_DOUBLE, &v);
  record("@" + name, &v, sizeof v);
}
void File::set_attr(const std::string& name, const std::string& v) {
  hid_t type = H5Tcopy(H5T_C_S1);
  H5Tset_size(type, v.size() + 1);
  H5Tset_strpad(type, H5T_STR_NULLTERM);
  write_attr(path_, id_, name, type, v.c_str());
  H5Tclose(type);
  record("@" + name, v.data(), v.size());
}

bool File::has_attr(const std::string& name) const { return H5Aexists(id_, name.c_str()) > 0; }
void File::describe(const std::string& dataset, const std::string& units, const std::string& description) {
  hid_t d = H5Dopen2(id_, dataset.c_str(), H5P_DEFAULT);
  if (d < 0) fail(path_, "has no dataset " + dataset + " to describe");
  for (const auto& [name, text] : {std::pair{"units", units}, std::pair{"description", description}}) {
    hid_t type = H5Tcopy(H5T_C_S1);
    H5Tset_size(type, text.size() + 1);
    H5Tset_strpad(type, H5T_STR_NULLTERM);
    write_attr(path_ + ":" + dataset, d, name, type, text.c_str());
    H5Tclose(type);
  }
  H5Dclose(d);
}

namespace {
hid_t open_attr(const std::string& path, hid_t file, const std::string& name) {
  if (H5Aexists(file, name.c_str()) <= 0) fail(path, "has no attribute " + name);
  hid_t a = H5Aopen(file, name.c_str(), H5P_DEFAULT);
  if (a < 0) fail(path, "cannot open attribute " + name);
  return a;
}
}  // namespace

namespace {
template <class T>
T read_scalar_attr(const std::string& path, hid_t file, const std::string& name) {
  hid_t a = open_attr(path, file, name);
  T v{};
  herr_t st = H5Aread(a, native_type<T>(), &v);
  H5Aclose(a);
  if (st < 0) fail(path, "cannot read attribute " + name);
  return v;
}
}  // namespace

int64_t File::attr_int(const std::string& name) const {
  const auto v = read_scalar_attr<int64_t>(path_, id_, name);
  record("@" + name, &v, sizeof v);
  return v;
}
double File::attr_double(const std::string& name) const {
  const auto v = read_scalar_attr<double>(path_, id_, name);
  record("@" + name, &v, sizeof v);
  return v;
}

std::string File::attr_string(const std::string& name) const {
  hid_t a = open_attr(path_, id_, name);
  hid_t type = H5Aget_type(a);
  const size_t size = H5Tget_size(type);
  std::string v(size, '\0');
  hid_t mem = H5Tcopy(H5T_C_S1);
  H5Tset_size(mem, size);
  herr_t st = H5Aread(a, mem, v.data());
  H5Tclose(mem);
  H5Tclose(type);
  H5Aclose(a);
  if (st < 0) fail(path_, "cannot read attribute " + name);
  while (!v.empty() && v.back() == '\0') v.pop_back();
  record("@" + name, v.data(), v.size());
  return v;
}

}  // namespace granpack::h5
