#include "apps/lockstep_io.h"

#include <ostream>

namespace pi2rh {

void write_event_header(std::ostream& o) { o << "t_s,event,from,to,cause\n"; }

void write_event_row(std::ostream& o, const CommanderEvent& e) {
  o << ns_to_s(e.t_ns) << ',' << to_string(e.kind) << ',' << to_string(e.from) << ','
    << to_string(e.to) << ',' << to_string(e.cause) << '\n';
}

}  // namespace pi2rh
