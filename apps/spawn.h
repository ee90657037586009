// Runs helper programs without a shell: the arguments go to the program exactly as given, so paths
// with spaces or quotes are safe and nothing is interpreted. Set-up and tool code.
#pragma once

#include <sys/types.h>

#include <string>
#include <vector>

namespace pi2rh {

// Runs argv[0] (a path; not looked up on PATH) with argv, stdin from /dev/null and stdout and
// stderr appended to log_path (created; "/dev/null" to discard). Blocks until it exits. Returns the
// program's exit status, or -1 when it could not be started or did not exit normally (*error says
// why).
int run_program(const std::vector<std::string>& argv, const std::string& log_path,
                std::string* error = nullptr);

// A child process started without waiting for it (the simulated vehicle of `pi2rh fly`), in its
// own process group, so a Ctrl-C at the terminal reaches the parent only and the parent decides
// when the child stops. Same I/O as run_program.
class ChildProcess {
 public:
  ChildProcess() = default;
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;
  ~ChildProcess();  // terminates a child still running (terminate(2 s))

  // Empty on success, else why not.
  std::string start(const std::vector<std::string>& argv, const std::string& log_path);
  pid_t pid() const { return pid_; }
  // Whether it still runs; once it has exited, its status is kept (exit_status()).
  bool running();
  // Its exit status once exited normally, 128 + signal when killed, -1 while running or unknown.
  int exit_status() const { return status_; }
  // SIGTERM, waits up to grace_s for the exit, then SIGKILL. Returns exit_status().
  int terminate(double grace_s);
  // Waits up to timeout_s for the exit; true when it exited.
  bool wait_for_exit(double timeout_s);

 private:
  pid_t pid_ = -1;
  int status_ = -1;
  bool reaped_ = false;
};

// The path of the running executable (/proc/self/exe), for starting another pi2rh subcommand.
std::string self_executable();

}  // namespace pi2rh
