#pragma once
// A thin RAII layer over the HDF5 C API: files, datasets of fixed-width numbers with up
// to two dimensions, and scalar or string attributes on the root group. Failures throw
// InputError naming the file and the object.
#include <hdf5.h>

#include <cstdint>
#include <string>
#include <vector>

namespace granpack::h5 {

class File {
 public:
  static File create(const std::string& path);  // truncates
  static File open_read(const std::string& path);
  File(File&& o) noexcept : id_(o.id_), path_(std::move(o.path_)) { o.id_ = -1; }
  File(const File&) = delete;
  ~File();
  void close();
  void flush();
  hid_t id() const { return id_; }
  const std::string& path() const { return path_; }

  template <class T>
  void write(const std::string& name, const std::vector<T>& data, size_t cols = 1);
  template <class T>
  std::vector<T> read(const std::string& name, size_t cols = 1) const;
  bool exists(const std::string& name) const;

  void set_attr(const std::string& name, int64_t v);
  void set_attr(const std::string& name, double v);
  void set_attr(const std::string& name, const std::string& v);
  int64_t attr_int(const std::string& name) const;
  double attr_double(const std::string& name) const;
  std::string attr_string(const std::string& name) const;
  bool has_attr(const std::string& name) const;

 private:
  File(hid_t id, std::string path) : id_(id), path_(std::move(path)) {}
  hid_t id_ = -1;
  std::string path_;
};


}  // namespace granpack::h5
