#pragma once
// Durability helpers: a file is fsynced before it is renamed into place, and the folder
// after, so that a crash never leaves a renamed but empty file. Every failure to write
// is a RunError naming the file and the system's reason ("No space left on device").
#include <functional>
#include <string>

namespace granpack {

void fsync_path(const std::string& path);
void fsync_parent_dir(const std::string& path);
// Writes path through `path.tmp`: write(tmp) fills it, then fsync and rename. On any
// failure the temporary is removed (a full disk gets its space back) and the error goes on.
void write_via_temporary(const std::string& path, const std::function<void(const std::string& tmp)>& write);
// Writes text to path through a temporary file, fsync and rename.
void write_file_atomically(const std::string& path, const std::string& text);
// For a small file the run must still update when the disk is full (the summary that
// says why the run failed): atomically when it can; otherwise rewritten in place, which
// reuses the blocks the old content frees. False when even that failed.
bool write_small_file_even_when_full(const std::string& path, const std::string& text);
// "<what>: <strerror(errno)>" for the last failed system call.
std::string with_system_reason(const std::string& what);

}  // namespace granpack
