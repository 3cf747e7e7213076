#pragma once
// A thin RAII layer over the HDF5 C API: files, datasets of fixed-width numbers with up
// to two dimensions, and scalar or string attributes on the root group. Failures throw
// InputError naming the file and the object.
#include <hdf5.h>

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace granpack::h5 {

class File {
 public:
  static File create(const std::string& path);  // truncates
  static File open_read(const std::string& path);
  File(File&& o) noexcept : id_(o.id_), path_(std::move(o.path_)), digest_(std::move(o.digest_)) { o.id_ = -1; }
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
  // The `units` and `description` attributes of a written dataset (for h5py, h5dump and
  // ParaView users; outside the content digest).
  void describe(const std::string& dataset, const std::string& units, const std::string& description);

  // A CRC-32 over every dataset and attribute this handle has written or read (names,
  // shapes and bytes, in name order): a writer stores it, a reader that read the same
  // objects recomputes it, so a file damaged inside its data is caught without a
  // manifest. The attribute named `exclude` (where the digest itself is kept) is left out.
  uint32_t content_digest(const std::string& exclude) const;

 private:
  File(hid_t id, std::string path) : id_(id), path_(std::move(path)) {}
  void record(const std::string& key, const void* bytes, size_t size, uint64_t rows = 0, uint64_t cols = 0) const;
  hid_t id_ = -1;
  std::string path_;
  mutable std::map<std::string, uint32_t> digest_;
};

}  // namespace granpack::h5
