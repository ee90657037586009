// The pi2rh command line: experiment (lockstep flights of a task), train (LWPR dynamics from
// flight logs), bench (timing and accuracy tables). The subcommands live in apps/*.cc; exit codes
// and the flag > file > default rule in apps/cli.h.
#include "apps/cli.h"

int main(int argc, char** argv) { return pi2rh::run_cli(argc, argv); }
