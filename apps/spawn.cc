#include "apps/spawn.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cstring>

extern char** environ;

namespace pi2rh {
namespace {

// posix_spawn with stdin from /dev/null and stdout+stderr appended to log_path; in a new process
// group when new_group. glibc's posix_spawn uses clone(CLONE_VM | CLONE_VFORK): the parent's
// pages are not copied-on-write, so its locked real-time memory takes no faults from it.
int spawn(const std::vector<std::string>& argv, const std::string& log_path, bool new_group,
          pid_t* pid, std::string* error) {
  auto fail = [&](const std::string& what, int err) {
    if (error) *error = what + ": " + std::strerror(err);
    return -1;
  };
  if (argv.empty()) return fail("no program", EINVAL);
  std::vector<char*> args;
  args.reserve(argv.size() + 1);
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);

  posix_spawn_file_actions_t actions;
  if (int e = posix_spawn_file_actions_init(&actions); e != 0) return fail("spawn set-up", e);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND,
                                   0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  short flags = POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF;
  sigset_t none, all;
  sigemptyset(&none);
  sigfillset(&all);
  posix_spawnattr_setsigmask(&attr, &none);
  posix_spawnattr_setsigdefault(&attr, &all);
  if (new_group) {
    flags |= POSIX_SPAWN_SETPGROUP;
    posix_spawnattr_setpgroup(&attr, 0);
  }
  posix_spawnattr_setflags(&attr, flags);
  const int e = posix_spawn(pid, args[0], &actions, &attr, args.data(), environ);
  posix_spawnattr_destroy(&attr);
  posix_spawn_file_actions_destroy(&actions);
  if (e != 0) return fail("cannot start " + argv[0], e);
  return 0;
}

int decode_status(int status) {
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return -1;
}

void sleep_ms(int ms) {
  timespec ts{0, static_cast<long>(ms) * 1000000L};
  nanosleep(&ts, nullptr);
}

}  // namespace

int run_program(const std::vector<std::string>& argv, const std::string& log_path,
                std::string* error) {
  pid_t pid = 0;
  if (spawn(argv, log_path, false, &pid, error) != 0) return -1;
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) {
      if (error) *error = "waiting for " + argv[0] + ": " + std::strerror(errno);
      return -1;
    }
  }
  if (!WIFEXITED(status)) {
    if (error) *error = argv[0] + " did not exit normally";
    return -1;
  }
  return WEXITSTATUS(status);
}

ChildProcess::~ChildProcess() {
  if (pid_ > 0 && !reaped_) terminate(2.0);
}

std::string ChildProcess::start(const std::vector<std::string>& argv, const std::string& log_path) {
  std::string err;
  pid_t pid = 0;
  if (spawn(argv, log_path, true, &pid, &err) != 0) return err;
  pid_ = pid;
  status_ = -1;
  reaped_ = false;
  return {};
}

bool ChildProcess::running() {
  if (pid_ <= 0 || reaped_) return false;
  int status = 0;
  const pid_t r = waitpid(pid_, &status, WNOHANG);
  if (r == pid_) {
    reaped_ = true;
    status_ = decode_status(status);
    return false;
  }
  return r == 0;
}

bool ChildProcess::wait_for_exit(double timeout_s) {
  const int steps = static_cast<int>(timeout_s * 100.0);
  for (int i = 0; i <= steps; ++i) {
    if (!running()) return true;
    sleep_ms(10);
  }
  return !running();
}

int ChildProcess::terminate(double grace_s) {
  if (pid_ <= 0 || reaped_) return status_;
  if (running()) {
    kill(pid_, SIGTERM);
    if (!wait_for_exit(grace_s)) {
      kill(pid_, SIGKILL);
      wait_for_exit(5.0);
    }
  }
  return status_;
}

std::string self_executable() {
  char buf[PATH_MAX];
  const ssize_t n = readlink("/proc/self/exe", buf, sizeof buf - 1);
  if (n <= 0) return {};
  buf[n] = '\0';
  return buf;
}

}  // namespace pi2rh
