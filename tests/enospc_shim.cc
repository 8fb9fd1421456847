// LD_PRELOAD shim for safety_test: write() (or, with FIELDCAL_ENOSPC_AT=fsync,
// fsync()) fails with ENOSPC on files under $FIELDCAL_ENOSPC_DIR (an
// absolute, canonical path), as on a full file system. Other files are left
// alone.
#include <dlfcn.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace {

bool Full(int fd, const char* call) {
  const char* dir = std::getenv("FIELDCAL_ENOSPC_DIR");
  const char* at = std::getenv("FIELDCAL_ENOSPC_AT");
  if (dir == nullptr || *dir == '\0') return false;
  if (std::strcmp(at != nullptr ? at : "write", call) != 0) return false;
  char link[64], path[4096];
  std::snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
  const ssize_t n = readlink(link, path, sizeof path - 1);
  if (n < 0) return false;
  path[n] = '\0';
  return std::strncmp(path, dir, std::strlen(dir)) == 0;
}

}  // namespace

extern "C" ssize_t write(int fd, const void* data, size_t size) {
  using Write = ssize_t (*)(int, const void*, size_t);
  static const Write real = reinterpret_cast<Write>(dlsym(RTLD_NEXT, "write"));
  if (Full(fd, "write")) {
    errno = ENOSPC;
    return -1;
  }
  return real(fd, data, size);
}

extern "C" int fsync(int fd) {
  using Fsync = int (*)(int);
  static const Fsync real = reinterpret_cast<Fsync>(dlsym(RTLD_NEXT, "fsync"));
  if (Full(fd, "fsync")) {
    errno = ENOSPC;
    return -1;
  }
  return real(fd);
}
