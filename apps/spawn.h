// Runs a helper program (the plotting scripts) without a shell: the arguments go to the program
// exactly as given, so paths with spaces or quotes are safe and nothing is interpreted. Set-up and
// tool code; blocks until the program exits.
#pragma once

#include <string>
#include <vector>

namespace pi2rh {

// Runs argv[0] (a path; not looked up on PATH) with argv, stdin from /dev/null and stdout and
// stderr appended to log_path (created; "/dev/null" to discard). Returns the program's exit status,
// or -1 when it could not be started or did not exit normally (*error says why).
int run_program(const std::vector<std::string>& argv, const std::string& log_path,
                std::string* error = nullptr);

}  // namespace pi2rh
