// Durable file writes: the one helper every result, database, trace and report file goes through,
// and the fault-injection hooks that count those writes (docs/faults.md).
//
// write_file_atomic(path, chunks) writes "<path>.tmp-<pid>", checks every write, fsyncs and closes
// it, renames it over `path` and fsyncs the folder, so `path` is either its old content or the whole
// new content. On any failure the temporary is removed and a DataError names the path and the errno
// text ("...: No space left on device").
//
// Hooks (read once from the environment at start-up; the count is shared with forked children, so
// "the n-th write" means the n-th of the whole command, however many processes it forks):
//   POSEBENCH_CRASH_AT=<n>       the n-th durable write stops half-way: half its bytes reach the
//                                temporary, then the command (its first process and the writer)
//                                gets SIGKILL, as if the machine had lost power mid-write.
//   POSEBENCH_FAIL_WRITE_AT=<n>  the n-th durable write fails with ENOSPC after half its bytes,
//                                as a full disk would; the command's own error handling runs.
// durable_point() counts a commit step that is not a file write (a database folder's rename), so a
// crash can also fall between the last file and the commit.
// Threads: safe from several threads (the counter is atomic); distinct paths only.
#pragma once

#include <sys/types.h>

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "datasets_tools/errors.h"

namespace posebench::data {

/// Writes the concatenation of `chunks` to `path` atomically (see above). Creates no folders.
void write_file_atomic(const std::string& path, const std::vector<std::string_view>& chunks);
inline void write_file_atomic(const std::string& path, std::string_view bytes) {
  write_file_atomic(path, std::vector<std::string_view>{bytes});
}

/// A commit step (e.g. renaming a finished temporary folder into place) counted by the hooks.
/// `what` names it in the injected error. Throws DataError (ENOSPC) when POSEBENCH_FAIL_WRITE_AT hits it.
void durable_point(const std::string& what);

/// fsync of a folder, so a rename inside it survives a power loss. Errors are ignored (some file
/// systems refuse fsync on folders); the rename itself already happened.
void sync_folder(const std::filesystem::path& dir);

/// True when a process with this id exists (kill(pid, 0) succeeds or fails with EPERM).
bool process_alive(pid_t pid);

/// Removes "<stem>.tmp-<pid>" and "<stem>.old-<pid>" entries (files or folders) in `dir` whose pid is
/// not running: what a killed writer leaves behind. Returns the paths removed. Never throws.
std::vector<std::string> remove_stale_temporaries(const std::filesystem::path& dir, const std::string& stem);

/// Removes every "*.tmp-<pid>" / "*.old-<pid>" entry directly in `dir` whose pid is not running.
std::vector<std::string> remove_stale_temporaries(const std::filesystem::path& dir);

}  // namespace posebench::data
