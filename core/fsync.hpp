#pragma once
// Durability helpers: a file is fsynced before it is renamed into place, and the folder
// after, so that a crash never leaves a renamed but empty file.
#include <string>

namespace granpack {

void fsync_path(const std::string& path);
void fsync_parent_dir(const std::string& path);
// Writes text to path through a temporary file, fsync and rename.
void write_file_atomically(const std::string& path, const std::string& text);

}  // namespace granpack
