// run_program passes its arguments to the program untouched: no shell sees them.
#include "apps/spawn.h"

#include <signal.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include <doctest/doctest.h>

namespace pi2rh {
namespace {

std::string read_all(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

TEST_CASE("arguments with spaces, quotes and shell syntax reach the program verbatim") {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / "pi2rh spawn 'test'";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string marker = (dir / "injected").string();
  const std::string log = (dir / "out log.txt").string();
  const std::string evil = "a b'; touch '" + marker + "'; echo '$(id)";
  REQUIRE(run_program({"/usr/bin/printf", "%s|%s", evil, dir.string()}, log) == 0);
  CHECK(read_all(log) == evil + "|" + dir.string());
  CHECK_FALSE(fs::exists(marker));
}

TEST_CASE("the program's exit status comes back; a missing program is an error, not a crash") {
  CHECK(run_program({"/bin/false"}, "/dev/null") == 1);
  CHECK(run_program({"/bin/true"}, "/dev/null") == 0);
  std::string err;
  CHECK(run_program({"/nonexistent/program"}, "/dev/null", &err) == -1);
  CHECK(err.find("/nonexistent/program") != std::string::npos);
}

}  // namespace
}  // namespace pi2rh

namespace pi2rh {
namespace {

TEST_CASE("ChildProcess: runs in its own process group, reports its exit status") {
  ChildProcess c;
  REQUIRE(c.start({"/bin/sh", "-c", "exit 3"}, "/dev/null").empty());
  CHECK(c.wait_for_exit(10.0));
  CHECK(c.exit_status() == 3);
  CHECK_FALSE(c.running());

  ChildProcess s;
  REQUIRE(s.start({"/bin/sleep", "30"}, "/dev/null").empty());
  CHECK(s.running());
  CHECK(getpgid(s.pid()) == s.pid());  // its own group: a terminal's Ctrl-C does not reach it
  CHECK(getpgid(s.pid()) != getpgid(0));
  CHECK(s.terminate(5.0) == 128 + SIGTERM);
  CHECK_FALSE(s.running());
}

TEST_CASE("ChildProcess: a missing program is an error at start, not a running child") {
  ChildProcess c;
  CHECK_FALSE(c.start({"/nonexistent/program"}, "/dev/null").empty());
  CHECK_FALSE(c.running());
  CHECK_FALSE(self_executable().empty());
}

}  // namespace
}  // namespace pi2rh
