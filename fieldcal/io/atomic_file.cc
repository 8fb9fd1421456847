#include "fieldcal/io/atomic_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace fieldcal::io {
namespace {

constexpr mode_t kNewFileMode = 0666;

// The process umask. It can only be read by setting it, so this sets it back
// at once; the apps create no files from other threads meanwhile.
mode_t CurrentUmask() {
  const mode_t mask = umask(0);
  umask(mask);
  return mask;
}

// 0 on success, else the errno of the failed write.
int WriteAll(int fd, const std::string& contents) {
  const char* data = contents.data();
  size_t left = contents.size();
  while (left > 0) {
    const ssize_t written = write(fd, data, left);
    if (written < 0) {
      if (errno == EINTR) continue;
      return errno;
    }
    data += written;
    left -= written;
  }
  return 0;
}

Status WriteError(const std::string& path, int error) {
  return IoError(path + ": cannot write: " + std::strerror(error));
}

// Where one output goes: a regular file replaced through a temporary, or a
// stream (standard output, a pipe, a device) written through.
struct Target {
  const OutputFile* file = nullptr;
  std::string path;       ///< the file renamed onto; empty for a stream
  std::string temp_path;  ///< its temporary, once written
};

// The target of `file`: a stream for "-", an existing pipe or character
// device; else the regular file, at the end of its symbolic links. Other
// existing things (a directory, a block device, a socket) are refused.
StatusOr<Target> TargetOf(const OutputFile& file) {
  Target target;
  target.file = &file;
  struct stat info;
  if (file.path == "-") return target;
  if (stat(file.path.c_str(), &info) != 0) {
    target.path = file.path;  // new, or a dangling link: replaced
    return target;
  }
  if (S_ISFIFO(info.st_mode) || S_ISCHR(info.st_mode)) return target;
  if (S_ISDIR(info.st_mode)) return WriteError(file.path, EISDIR);
  if (!S_ISREG(info.st_mode)) {
    return IoError(file.path + ": cannot write: not a regular file, pipe or "
                   "character device");
  }
  char resolved[PATH_MAX];
  target.path = realpath(file.path.c_str(), resolved) ? resolved : file.path;
  return target;
}

// Writes `contents` to a new temporary file next to `path`, named in
// *temp_path; on failure removes it.
Status WriteTemporary(const std::string& path, const std::string& contents,
                      std::string* temp_path) {
  *temp_path = path + ".tmp.XXXXXX";
  const int fd = mkstemp(temp_path->data());
  if (fd < 0) return WriteError(path, errno);

  int error = WriteAll(fd, contents);
  if (error == 0 && fchmod(fd, kNewFileMode & ~CurrentUmask()) != 0) {
    error = errno;
  }
  if (error == 0 && fsync(fd) != 0) error = errno;
  if (close(fd) != 0 && error == 0) error = errno;
  if (error != 0) {
    unlink(temp_path->c_str());
    temp_path->clear();
    return WriteError(path, error);
  }
  return Status::Ok();
}

// Writes a stream target through.
Status WriteStream(const OutputFile& file) {
  if (file.path == "-") {
    const int error = WriteAll(STDOUT_FILENO, file.contents);
    return error == 0 ? Status::Ok() : WriteError("standard output", error);
  }
  const int fd = open(file.path.c_str(), O_WRONLY | O_CLOEXEC);
  if (fd < 0) return WriteError(file.path, errno);
  int error = WriteAll(fd, file.contents);
  if (close(fd) != 0 && error == 0) error = errno;
  return error == 0 ? Status::Ok() : WriteError(file.path, error);
}

void RemoveTemporaries(const std::vector<Target>& targets, size_t from) {
  for (size_t i = from; i < targets.size(); ++i) {
    if (!targets[i].temp_path.empty()) unlink(targets[i].temp_path.c_str());
  }
}

}  // namespace

Status WriteFileAtomically(const std::string& path,
                           const std::string& contents) {
  return WriteFilesAtomically({{path, contents}});
}

Status WriteFilesAtomically(const std::vector<OutputFile>& files,
                            const std::atomic<bool>* cancel) {
  std::vector<Target> targets;
  for (const OutputFile& file : files) {
    StatusOr<Target> target = TargetOf(file);
    if (!target.ok()) return target.status();
    targets.push_back(*target);
  }
  Status status;
  for (Target& t : targets) {
    if (t.path.empty()) continue;
    status = WriteTemporary(t.path, t.file->contents, &t.temp_path);
    if (!status.ok()) break;
  }
  if (status.ok() && cancel != nullptr && cancel->load()) {
    status = Cancelled("cancelled");
  }
  for (size_t i = 0; status.ok() && i < targets.size(); ++i) {
    if (targets[i].path.empty()) status = WriteStream(*targets[i].file);
  }
  if (!status.ok()) {
    RemoveTemporaries(targets, 0);
    return status;
  }
  for (size_t i = 0; i < targets.size(); ++i) {
    const Target& t = targets[i];
    if (t.path.empty() ||
        std::rename(t.temp_path.c_str(), t.path.c_str()) == 0) {
      continue;
    }
    status = WriteError(t.path, errno);
    for (size_t k = 0; k < i; ++k) {
      if (!targets[k].path.empty()) unlink(targets[k].path.c_str());
    }
    RemoveTemporaries(targets, i);
    break;
  }
  return status;
}

}  // namespace fieldcal::io
