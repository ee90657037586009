// Model files (binary and text) for Lwpr. One field list (LwprIo::visit) drives writing and
// reading in both formats, so the two cannot drift apart.
//
// Binary layout, every integer and double little-endian regardless of the host:
//   "PI2RHLWP" (8 bytes) | u32 version | u32 reserved (0) | u64 payload bytes | payload |
//   u32 CRC-32 (IEEE 802.3, reflected 0xEDB88320) of everything before it.
// Doubles are stored as their IEEE-754 binary64 bit patterns, so the round trip is exact.
// Text layout: one "name value..." line per field, numbers in shortest round-trip form
// (std::to_chars), first line "pi2rh-lwpr-text <version>", last line "end".
// Versions: 2 adds prune_rule after update_D; version-1 files (without it) still read, with the
// narrower-removal rule they were trained with.
#include <array>
#include <bit>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <istream>
#include <ostream>
#include <sstream>
#include <system_error>

#include "learning/lwpr.h"
#include "learning/lwpr_internal.h"

namespace pi2rh {

namespace {

using lwpr_detail::kNumRfFields;
using lwpr_detail::kRfFieldNames;
using lwpr_detail::rf_block_size;
using lwpr_detail::rf_field_offset;
using lwpr_detail::rf_field_size;

constexpr char kMagic[8] = {'P', 'I', '2', 'R', 'H', 'L', 'W', 'P'};
constexpr std::size_t kHeaderBytes = 8 + 4 + 4 + 8;
constexpr const char* kTextMagic = "pi2rh-lwpr-text";
constexpr std::uint64_t kMaxRfsPerOutput = 1u << 20;  // sanity bound against crafted files

constexpr std::array<std::uint32_t, 256> make_crc_table() {
  std::array<std::uint32_t, 256> t{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? (0xEDB88320u ^ (c >> 1)) : (c >> 1);
    t[i] = c;
  }
  return t;
}
constexpr std::array<std::uint32_t, 256> kCrcTable = make_crc_table();

std::uint32_t crc32(const std::uint8_t* data, std::size_t n) {
  return lwpr_crc32(std::span<const std::uint8_t>(data, n));
}

[[noreturn]] void fail(const std::string& msg) { throw LwprFileError("LWPR model file: " + msg); }

// ---- binary archive -------------------------------------------------------------------------

struct BinWriter {
  static constexpr bool kReading = false;
  static constexpr std::uint32_t version = Lwpr::kBinaryVersion;
  std::vector<std::uint8_t> buf;
  void put(std::uint64_t v, int bytes) {
    for (int i = 0; i < bytes; ++i) buf.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
  }
  void u32(const char*, std::uint32_t& v) { put(v, 4); }
  void u64(const char*, std::uint64_t& v) { put(v, 8); }
  void f64(const char*, double& v) { put(std::bit_cast<std::uint64_t>(v), 8); }
  void f64s(const char*, double* v, std::size_t n) {
    for (std::size_t i = 0; i < n; ++i) put(std::bit_cast<std::uint64_t>(v[i]), 8);
  }
  void label(const char*, std::uint32_t) {}
};

struct BinReader {
  static constexpr bool kReading = true;
  const std::uint8_t* p = nullptr;
  std::size_t n = 0;
  std::uint32_t version = 0;  // of the file being read
  std::size_t pos = 0;
  std::uint64_t get(int bytes, const char* name) {
    if (n - pos < static_cast<std::size_t>(bytes)) {
      fail(std::string("payload ends inside field '") + name + "'");
    }
    std::uint64_t v = 0;
    for (int i = 0; i < bytes; ++i)
      v |= static_cast<std::uint64_t>(p[pos + static_cast<std::size_t>(i)]) << (8 * i);
    pos += static_cast<std::size_t>(bytes);
    return v;
  }
  void u32(const char* name, std::uint32_t& v) { v = static_cast<std::uint32_t>(get(4, name)); }
  void u64(const char* name, std::uint64_t& v) { v = get(8, name); }
  void f64(const char* name, double& v) { v = std::bit_cast<double>(get(8, name)); }
  void f64s(const char* name, double* v, std::size_t count) {
    if ((n - pos) / 8 < count) fail(std::string("payload ends inside field '") + name + "'");
    for (std::size_t i = 0; i < count; ++i) v[i] = std::bit_cast<double>(get(8, name));
  }
  void label(const char*, std::uint32_t) {}
  // Bytes left in the payload; -1 when unknown.
  std::int64_t remaining() const { return static_cast<std::int64_t>(n - pos); }
  static constexpr std::size_t kMinBytesPerDouble = 8;
  static constexpr std::size_t kMinOutputBytes = 8 + 4;  // n_pruned, n_rf
};

// ---- text archive ---------------------------------------------------------------------------

struct TextWriter {
  static constexpr bool kReading = false;
  static constexpr std::uint32_t version = Lwpr::kTextVersion;
  std::ostream& os;
  void num(double v) {
    char b[32];
    const auto r = std::to_chars(b, b + sizeof b, v);
    os << ' ' << std::string_view(b, static_cast<std::size_t>(r.ptr - b));
  }
  void u32(const char* name, std::uint32_t& v) { os << name << ' ' << v << '\n'; }
  void u64(const char* name, std::uint64_t& v) { os << name << ' ' << v << '\n'; }
  void f64(const char* name, double& v) {
    os << name;
    num(v);
    os << '\n';
  }
  void f64s(const char* name, double* v, std::size_t n) {
    os << name;
    for (std::size_t i = 0; i < n; ++i) num(v[i]);
    os << '\n';
  }
  void label(const char* name, std::uint32_t i) { os << name << ' ' << i << '\n'; }
};

struct TextReader {
  static constexpr bool kReading = true;
  std::istream& is;
  std::uint32_t version = 0;  // of the file being read
  int line_no = 0;
  std::vector<std::string> tok;
  std::int64_t end_pos = -1;  // stream position of the end, -1 when the stream cannot seek

  // Bytes left in the stream; -1 when unknown.
  std::int64_t remaining() const {
    if (end_pos < 0) return -1;
    const std::int64_t here = static_cast<std::int64_t>(is.tellg());
    return here < 0 ? -1 : end_pos - here;
  }
  // Every value takes at least a separator and one digit; an output, its three short lines.
  static constexpr std::size_t kMinBytesPerDouble = 2;
  static constexpr std::size_t kMinOutputBytes = 3 * 4;

  [[noreturn]] void bad(const std::string& msg) const {
    fail("line " + std::to_string(line_no) + ": " + msg);
  }
  // Reads the next non-empty line and checks that it is "name" followed by count values.
  void next(const char* name, std::size_t count) {
    std::string line;
    for (;;) {
      if (!std::getline(is, line)) {
        ++line_no;
        bad(std::string("file ends where '") + name + "' was expected (truncated?)");
      }
      ++line_no;
      if (line.find_first_not_of(" \t\r") != std::string::npos) break;
    }
    tok.clear();
    std::istringstream ss(line);
    std::string t;
    while (ss >> t) tok.push_back(t);
    if (tok[0] != name) bad(std::string("expected '") + name + "', found '" + tok[0] + "'");
    if (tok.size() != count + 1) {
      bad(std::string("'") + name + "' needs " + std::to_string(count) + " value(s), found " +
          std::to_string(tok.size() - 1));
    }
  }
  template <class T>
  T parse_int(const std::string& s, const char* name) const {
    T v{};
    const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
    if (r.ec != std::errc() || r.ptr != s.data() + s.size()) {
      bad(std::string("bad integer '") + s + "' in '" + name + "'");
    }
    return v;
  }
  double parse_double(const std::string& s, const char* name) const {
    double v = 0.0;
    const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
    if (r.ec != std::errc() || r.ptr != s.data() + s.size()) {
      bad(std::string("bad number '") + s + "' in '" + name + "'");
    }
    return v;
  }
  void u32(const char* name, std::uint32_t& v) {
    next(name, 1);
    v = parse_int<std::uint32_t>(tok[1], name);
  }
  void u64(const char* name, std::uint64_t& v) {
    next(name, 1);
    v = parse_int<std::uint64_t>(tok[1], name);
  }
  void f64(const char* name, double& v) {
    next(name, 1);
    v = parse_double(tok[1], name);
  }
  void f64s(const char* name, double* v, std::size_t n) {
    next(name, n);
    for (std::size_t i = 0; i < n; ++i) v[i] = parse_double(tok[i + 1], name);
  }
  void label(const char* name, std::uint32_t i) {
    next(name, 1);
    if (parse_int<std::uint32_t>(tok[1], name) != i) {
      bad(std::string("expected '") + name + " " + std::to_string(i) + "'");
    }
  }
};

void check_finite(const double* v, std::size_t n, const std::string& what) {
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(v[i])) fail("non-finite value in " + what);
  }
}

}  // namespace

std::uint32_t lwpr_crc32(std::span<const std::uint8_t> bytes, std::uint32_t crc) {
  std::uint32_t c = crc ^ 0xFFFFFFFFu;
  for (std::uint8_t b : bytes) c = kCrcTable[(c ^ b) & 0xFFu] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

// Field list shared by all formats. When reading, sizes come from fields read before them, and
// every value is checked before the model is returned.
struct LwprIo {
  template <class A>
  static void visit(A& a, Lwpr& m) {
    LwprConfig& c = m.cfg_;
    std::uint32_t n_in = static_cast<std::uint32_t>(c.n_in),
                  n_out = static_cast<std::uint32_t>(c.n_out);
    std::uint32_t kernel = static_cast<std::uint32_t>(c.kernel);
    std::uint32_t diag_only = c.diag_only, meta = c.meta, update_d_flag = c.update_D;
    a.u32("n_in", n_in);
    a.u32("n_out", n_out);
    a.u32("kernel", kernel);
    a.u32("diag_only", diag_only);
    a.u32("meta", meta);
    a.u32("update_D", update_d_flag);
    // Version 1 files predate the choice and were trained with the narrower-removal rule.
    std::uint32_t prune_rule = static_cast<std::uint32_t>(c.prune_rule);
    if (a.version >= 2) {
      a.u32("prune_rule", prune_rule);
    } else {
      prune_rule = static_cast<std::uint32_t>(LwprPruneRule::kNarrower);
    }
    if constexpr (A::kReading) {
      if (n_in < 1 || n_in > static_cast<std::uint32_t>(kLwprMaxIn)) {
        fail("n_in = " + std::to_string(n_in) + " out of range");
      }
      if (n_out < 1 || n_out > 1024) fail("n_out = " + std::to_string(n_out) + " out of range");
      if (kernel > 1) fail("unknown kernel " + std::to_string(kernel));
      if (diag_only > 1 || meta > 1 || update_d_flag > 1) fail("a flag is neither 0 nor 1");
      if (prune_rule > 1) fail("unknown prune_rule " + std::to_string(prune_rule));
      // The dimensions against the bytes left, before anything is sized by them: 11 scalars,
      // init_D and init_alpha (n_in^2 each), norm_in, norm_out, n_data, mean_x and var_x, and per
      // output n_pruned and n_rf.
      const std::uint64_t values =
          11 + 2 * std::uint64_t{n_in} * n_in + 3 * std::uint64_t{n_in} + n_out + 1;
      const std::uint64_t need = values * A::kMinBytesPerDouble + n_out * A::kMinOutputBytes;
      if (const std::int64_t left = a.remaining();
          left >= 0 && need > static_cast<std::uint64_t>(left)) {
        fail("n_in = " + std::to_string(n_in) + ", n_out = " + std::to_string(n_out) + " need " +
             std::to_string(need) + " bytes, " + std::to_string(left) +
             " are left (truncated or corrupt file)");
      }
      c = LwprConfig{};
      c.n_in = static_cast<int>(n_in);
      c.n_out = static_cast<int>(n_out);
      c.kernel = static_cast<LwprKernel>(kernel);
      c.diag_only = diag_only != 0;
      c.meta = meta != 0;
      c.update_D = update_d_flag != 0;
      c.prune_rule = static_cast<LwprPruneRule>(prune_rule);
      c.init_D_full.resize(static_cast<std::size_t>(n_in) * n_in);
      c.init_alpha_full.resize(static_cast<std::size_t>(n_in) * n_in);
      c.norm_in.resize(n_in);
      c.norm_out.resize(n_out);
    }
    a.f64("init_D_spherical", c.init_D_spherical);
    a.f64("init_alpha", c.init_alpha);
    a.f64("w_gen", c.w_gen);
    a.f64("w_prune", c.w_prune);
    a.f64("meta_rate", c.meta_rate);
    a.f64("penalty", c.penalty);
    a.f64("init_lambda", c.init_lambda);
    a.f64("final_lambda", c.final_lambda);
    a.f64("tau_lambda", c.tau_lambda);
    a.f64("init_S2", c.init_S2);
    a.f64("add_threshold", c.add_threshold);
    a.f64s("init_D", c.init_D_full.data(), c.init_D_full.size());
    a.f64s("init_alpha_full", c.init_alpha_full.data(), c.init_alpha_full.size());
    a.f64s("norm_in", c.norm_in.data(), c.norm_in.size());
    a.f64s("norm_out", c.norm_out.data(), c.norm_out.size());
    if constexpr (A::kReading) {
      const std::string err = c.validate();
      if (!err.empty()) fail("invalid parameters: " + err);
      const LwprConfig copy = c;
      std::string e2;
      if (m.configure(copy, &e2) != Status::kOk) fail("invalid parameters: " + e2);
    }
    a.u64("n_data", m.n_data_);
    a.f64s("mean_x", m.mean_x_.data(), m.mean_x_.size());
    a.f64s("var_x", m.var_x_.data(), m.var_x_.size());
    if constexpr (A::kReading) {
      check_finite(m.mean_x_.data(), m.mean_x_.size(), "mean_x");
      check_finite(m.var_x_.data(), m.var_x_.size(), "var_x");
    }
    const int n = m.n_in_;
    for (std::uint32_t o = 0; o < static_cast<std::uint32_t>(m.n_out_); ++o) {
      Lwpr::Sub& sub = m.sub_[o];
      a.label("output", o);
      a.u64("n_pruned", sub.n_pruned);
      std::uint32_t n_rf = static_cast<std::uint32_t>(sub.rfs.size());
      a.u32("n_rf", n_rf);
      if constexpr (A::kReading) {
        // Bound the count before allocating anything for it: by a sanity maximum, and by the
        // bytes left (each RF stores its block of doubles plus two u32 and four doubles, at least
        // five doubles' worth).
        if (n_rf > kMaxRfsPerOutput) {
          fail("n_rf = " + std::to_string(n_rf) + " is more than the " +
               std::to_string(kMaxRfsPerOutput) + " RFs per output this build reads");
        }
        const std::int64_t left = a.remaining();
        const std::uint64_t min_rf_bytes = (rf_block_size(n) + 5) * A::kMinBytesPerDouble;
        if (left >= 0 && n_rf > static_cast<std::uint64_t>(left) / min_rf_bytes) {
          fail("n_rf = " + std::to_string(n_rf) + " RFs cannot fit in the " + std::to_string(left) +
               " bytes left (truncated or corrupt file)");
        }
        sub.rfs.clear();
        if (left >= 0) sub.rfs.reserve(n_rf);  // bounded by the file size just checked
      }
      for (std::uint32_t k = 0; k < n_rf; ++k) {
        if constexpr (A::kReading) sub.rfs.emplace_back();
        LwprRf& rf = sub.rfs[k];
        const std::string where = "output " + std::to_string(o) + " RF " + std::to_string(k);
        a.label("rf", k);
        std::uint32_t n_reg = static_cast<std::uint32_t>(rf.n_reg), trust = rf.trustworthy;
        a.u32("n_reg", n_reg);
        a.u32("trustworthy", trust);
        a.f64("beta0", rf.beta0);
        a.f64("sum_e2", rf.sum_e2);
        a.f64("SSp", rf.SSp);
        a.f64("w", rf.w);
        if constexpr (A::kReading) {
          if (n_reg < 1 || n_reg > static_cast<std::uint32_t>(n)) {
            fail(where + ": n_reg = " + std::to_string(n_reg) + " not in [1, n_in]");
          }
          if (trust > 1) fail(where + ": trustworthy flag is neither 0 nor 1");
          rf.n_reg = static_cast<int>(n_reg);
          rf.trustworthy = trust != 0;
          rf.v.assign(rf_block_size(n), 0.0);
        }
        for (int f = 0; f < kNumRfFields; ++f) {
          a.f64s(kRfFieldNames[f], rf.v.data() + rf_field_offset(f, n), rf_field_size(f, n));
        }
        if constexpr (A::kReading) {
          check_finite(&rf.beta0, 1, where);
          check_finite(&rf.sum_e2, 1, where);
          check_finite(&rf.SSp, 1, where);
          check_finite(&rf.w, 1, where);
          check_finite(rf.v.data(), rf.v.size(), where);
          lwpr_detail::RfPtr<const double> p(rf.v.data(), n);
          for (int j = 0; j < rf.n_reg; ++j) {
            if (!(p.SSs2[j] > 0.0) || !(p.sum_w[j] > 0.0)) {
              fail(where + ": non-positive SSs2 or sum_w in direction " + std::to_string(j));
            }
          }
          if (rf.trustworthy && !(p.n_data[0] > 2.0 * n)) {
            fail(where + ": marked trustworthy with too little data");
          }
        }
      }
    }
  }
};

std::vector<std::uint8_t> Lwpr::to_bytes() const {
  if (!configured_) throw LwprFileError("LWPR model file: cannot save an unconfigured model");
  BinWriter w;
  w.buf.insert(w.buf.end(), kMagic, kMagic + 8);
  w.put(kBinaryVersion, 4);
  w.put(0, 4);
  w.put(0, 8);                                 // payload size, patched below
  LwprIo::visit(w, const_cast<Lwpr&>(*this));  // the writer only reads the fields
  const std::uint64_t payload = w.buf.size() - kHeaderBytes;
  for (int i = 0; i < 8; ++i)
    w.buf[16 + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(payload >> (8 * i));
  w.put(crc32(w.buf.data(), w.buf.size()), 4);
  return std::move(w.buf);
}

Lwpr Lwpr::from_bytes(std::span<const std::uint8_t> b) {
  auto rd = [&b](std::size_t off, int bytes) {
    std::uint64_t v = 0;
    for (int i = 0; i < bytes; ++i)
      v |= static_cast<std::uint64_t>(b[off + static_cast<std::size_t>(i)]) << (8 * i);
    return v;
  };
  if (b.size() < 8) fail("truncated: only " + std::to_string(b.size()) + " bytes");
  if (std::memcmp(b.data(), kMagic, 8) != 0) fail("not a pi2rh LWPR binary model (bad magic)");
  if (b.size() < kHeaderBytes + 4) {
    fail("truncated: " + std::to_string(b.size()) + " bytes, the header alone needs " +
         std::to_string(kHeaderBytes + 4));
  }
  const std::uint64_t version = rd(8, 4);
  if (version > kBinaryVersion) {
    fail("format version " + std::to_string(version) + " is newer than this build reads (" +
         std::to_string(kBinaryVersion) + ")");
  }
  if (version == 0) fail("format version 0 is not valid");
  const std::uint64_t payload = rd(16, 8);
  const std::uint64_t expected = kHeaderBytes + payload + 4;
  if (payload > b.size() || b.size() != expected) {
    fail("size mismatch: header announces " + std::to_string(payload) + " payload bytes (file of " +
         std::to_string(expected) + " bytes) but the file has " + std::to_string(b.size()) +
         (b.size() < expected ? " (truncated)" : " (trailing data)"));
  }
  const std::size_t body = b.size() - 4;
  const std::uint32_t stored = static_cast<std::uint32_t>(rd(body, 4));
  const std::uint32_t actual = crc32(b.data(), body);
  if (stored != actual) fail("checksum mismatch (file corrupt)");
  BinReader r{b.data() + kHeaderBytes, static_cast<std::size_t>(payload),
              static_cast<std::uint32_t>(version)};
  Lwpr m;
  LwprIo::visit(r, m);
  if (r.pos != r.n) fail("corrupt payload: " + std::to_string(r.n - r.pos) + " unread bytes");
  m.rebuild_cache();
  return m;
}

namespace {
std::string errno_text() { return std::strerror(errno); }
}  // namespace

void Lwpr::save_binary(const std::string& path) const {
  const std::vector<std::uint8_t> bytes = to_bytes();
  const std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
    if (!f) throw LwprFileError("LWPR model file: cannot open " + tmp + ": " + errno_text());
    f.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
    f.flush();
    if (!f) throw LwprFileError("LWPR model file: write to " + tmp + " failed");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    throw LwprFileError("LWPR model file: cannot rename " + tmp + " to " + path + ": " +
                        errno_text());
  }
}

Lwpr Lwpr::load_binary(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw LwprFileError("LWPR model file: cannot open " + path + ": " + errno_text());
  std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(f)),
                                  std::istreambuf_iterator<char>());
  if (f.bad()) throw LwprFileError("LWPR model file: read error on " + path);
  try {
    return from_bytes(bytes);
  } catch (const LwprFileError& e) {
    throw LwprFileError(std::string(e.what()) + " [" + path + "]");
  }
}

void Lwpr::write_text(std::ostream& os) const {
  if (!configured_) throw LwprFileError("LWPR model file: cannot save an unconfigured model");
  os << kTextMagic << ' ' << kTextVersion << '\n';
  TextWriter w{os};
  LwprIo::visit(w, const_cast<Lwpr&>(*this));  // the writer only reads the fields
  os << "end\n";
  if (!os) throw LwprFileError("LWPR model file: text write failed");
}

Lwpr Lwpr::read_text(std::istream& is) {
  std::string first;
  if (!std::getline(is, first)) fail("empty text model");
  std::istringstream ss(first);
  std::string magic;
  std::uint64_t version = 0;
  if (!(ss >> magic) || magic != kTextMagic) fail("not a pi2rh LWPR text model (bad first line)");
  if (!(ss >> version)) fail("line 1: missing format version");
  if (version > kTextVersion) {
    fail("text format version " + std::to_string(version) + " is newer than this build reads (" +
         std::to_string(kTextVersion) + ")");
  }
  if (version == 0) fail("text format version 0 is not valid");
  TextReader r{is, static_cast<std::uint32_t>(version), 1, {}};
  if (const std::streampos here = is.tellg(); here != std::streampos(-1)) {
    is.seekg(0, std::ios::end);
    const std::streampos end = is.tellg();
    is.seekg(here);
    if (end != std::streampos(-1) && is) r.end_pos = static_cast<std::int64_t>(end);
  }
  Lwpr m;
  LwprIo::visit(r, m);
  r.next("end", 0);
  m.rebuild_cache();
  return m;
}

void Lwpr::save_text(const std::string& path) const {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp, std::ios::trunc);
    if (!f) throw LwprFileError("LWPR model file: cannot open " + tmp + ": " + errno_text());
    write_text(f);
    f.flush();
    if (!f) throw LwprFileError("LWPR model file: write to " + tmp + " failed");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    throw LwprFileError("LWPR model file: cannot rename " + tmp + " to " + path + ": " +
                        errno_text());
  }
}

Lwpr Lwpr::load_text(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw LwprFileError("LWPR model file: cannot open " + path + ": " + errno_text());
  try {
    return read_text(f);
  } catch (const LwprFileError& e) {
    throw LwprFileError(std::string(e.what()) + " [" + path + "]");
  }
}

}  // namespace pi2rh
