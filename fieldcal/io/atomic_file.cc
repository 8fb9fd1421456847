#include "fieldcal/io/atomic_file.h"

#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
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

// Writes `contents` to a new temporary file next to `path`, named in
// *temp_path; on failure removes it.
Status WriteTemporary(const std::string& path, const std::string& contents,
                      std::string* temp_path) {
  *temp_path = path + ".tmp.XXXXXX";
  const int fd = mkstemp(temp_path->data());
  if (fd < 0) return IoError(path + ": cannot write: " + std::strerror(errno));

  int error = WriteAll(fd, contents);
  if (error == 0 && fchmod(fd, kNewFileMode & ~CurrentUmask()) != 0) {
    error = errno;
  }
  if (close(fd) != 0 && error == 0) error = errno;
  if (error != 0) {
    unlink(temp_path->c_str());
    return IoError(path + ": cannot write: " + std::strerror(error));
  }
  return Status::Ok();
}

}  // namespace

Status WriteFileAtomically(const std::string& path,
                           const std::string& contents) {
  return WriteFilesAtomically({{path, contents}});
}

Status WriteFilesAtomically(const std::vector<OutputFile>& files) {
  std::vector<std::string> temp_paths;
  Status status;
  for (const OutputFile& file : files) {
    std::string temp_path;
    status = WriteTemporary(file.path, file.contents, &temp_path);
    if (!status.ok()) break;
    temp_paths.push_back(temp_path);
  }
  size_t renamed = 0;
  for (; status.ok() && renamed < temp_paths.size(); ++renamed) {
    const std::string& path = files[renamed].path;
    if (std::rename(temp_paths[renamed].c_str(), path.c_str()) != 0) {
      status = IoError(path + ": cannot write: " + std::strerror(errno));
      break;
    }
  }
  if (!status.ok()) {
    for (size_t i = 0; i < renamed; ++i) unlink(files[i].path.c_str());
    for (size_t i = renamed; i < temp_paths.size(); ++i) {
      unlink(temp_paths[i].c_str());
    }
  }
  return status;
}

}  // namespace fieldcal::io
