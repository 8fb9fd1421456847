#include "apps/interrupt.h"

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstring>

namespace fieldcal::apps {
namespace {

enum State : int { kComputing, kWriting, kExiting };

// Lock-free, so the handler may use them.
static_assert(std::atomic<int>::is_always_lock_free);
static_assert(std::atomic<bool>::is_always_lock_free);
std::atomic<int> state{kComputing};
std::atomic<int> received{0};  // the signal recorded while writing
std::atomic<bool> cancel{false};
static_assert(std::atomic<pid_t>::is_always_lock_free);
std::atomic<pid_t> children[kMaxChildren];  // 0: an empty slot

const char* Line(int signal) {
  return signal == SIGINT ? "fieldcal: interrupted (SIGINT)\n"
                          : "fieldcal: terminated (SIGTERM)\n";
}

// Async-signal-safe: atomics, strlen, write, kill, waitpid and _exit only.
void Handle(int signal) {
  int expected = kComputing;
  if (state.compare_exchange_strong(expected, kExiting)) {
    const char* line = Line(signal);
    const ssize_t ignored = write(STDERR_FILENO, line, std::strlen(line));
    (void)ignored;
    for (const std::atomic<pid_t>& child : children) {
      if (const pid_t pid = child.load(); pid > 0) kill(pid, signal);
    }
    // Each child removes its temporaries before it ends: wait for that.
    for (const std::atomic<pid_t>& child : children) {
      if (const pid_t pid = child.load(); pid > 0) waitpid(pid, nullptr, 0);
    }
    _exit(128 + signal);
  }
  if (expected == kWriting && !cancel.load()) {
    received.store(signal);
    cancel.store(true);
  }
  // kExiting: another thread's handler is ending the process.
}

}  // namespace

void InstallInterruptHandler() {
  struct sigaction action;
  std::memset(&action, 0, sizeof action);
  action.sa_handler = Handle;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

void SetChild(int slot, pid_t pid) { children[slot].store(pid); }

Status WriteOutputs(const std::vector<io::OutputFile>& files) {
  int expected = kComputing;
  if (!state.compare_exchange_strong(expected, kWriting)) {
    for (;;) pause();  // a handler is ending the process
  }
  const Status status = io::WriteFilesAtomically(files, &cancel);
  if (status.code() != StatusCode::kCancelled) return status;
  const std::string line = Line(received.load());
  return Cancelled(line.substr(10, line.size() - 11));  // "fieldcal: ", "\n"
}

int InterruptExitCode() { return 128 + received.load(); }

}  // namespace fieldcal::apps
