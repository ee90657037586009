#include "models/lwpr_dynamics_file.h"

#include <charconv>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <span>
#include <sstream>
#include <stdexcept>
#include <string_view>
#include <system_error>
#include <vector>

#include "learning/lwpr_flat_export.h"

namespace pi2rh {
namespace {

constexpr const char* kMagic = "pi2rh-lwpr-dynamics";
const char* kFeatureNames[kMaxLwprInputs] = {"roll", "pitch", "yaw", "thrust", "vx", "vy", "vz"};

}  // namespace

LwprInputSet parse_lwpr_inputs(const std::string& csv) {
  LwprInputSet s;
  s.n = 0;
  std::stringstream ss(csv);
  std::string item;
  while (std::getline(ss, item, ',')) {
    int f = -1;
    for (int i = 0; i < kMaxLwprInputs; ++i) {
      if (item == kFeatureNames[i]) f = i;
    }
    if (f < 0)
      throw std::invalid_argument("unknown LWPR input '" + item +
                                  "' (expected roll, pitch, yaw, thrust, vx, vy, vz)");
    for (int i = 0; i < s.n; ++i) {
      if (static_cast<int>(s.feature[i]) == f)
        throw std::invalid_argument("LWPR input '" + item + "' given twice");
    }
    if (s.n == kMaxLwprInputs) throw std::invalid_argument("too many LWPR inputs");
    s.feature[s.n++] = static_cast<LwprFeature>(f);
  }
  if (s.n == 0) throw std::invalid_argument("no LWPR inputs given");
  return s;
}

std::string format_lwpr_inputs(const LwprInputSet& s) {
  std::string r;
  for (int i = 0; i < s.n; ++i) {
    if (i) r += ',';
    r += kFeatureNames[static_cast<int>(s.feature[i])];
  }
  return r;
}

namespace {

constexpr std::uint64_t kMaxModelBytes = std::uint64_t{1} << 30;  // sanity bound of lwpr_bytes
constexpr std::size_t kMaxHeaderLine = 256;  // longer header lines mean a foreign file

std::uint32_t crc_of(std::string_view text, std::uint32_t crc = 0) {
  return lwpr_crc32(std::span<const std::uint8_t>(
                        reinterpret_cast<const std::uint8_t*>(text.data()), text.size()),
                    crc);
}

std::string hex8(std::uint32_t v) {
  char b[9];
  std::snprintf(b, sizeof b, "%08x", v);
  return b;
}

}  // namespace

void save_lwpr_dynamics(const std::string& path, const LwprDynamics& d) {
  const std::vector<std::uint8_t> bytes = d.model.to_bytes();
  std::ostringstream head;
  head << kMagic << ' ' << kLwprDynamicsFileVersion << '\n'
       << "inputs " << format_lwpr_inputs(d.inputs) << '\n'
       << "outputs xdd,ydd,zdd\n"
       << "lwpr_bytes " << bytes.size() << '\n';
  const std::string h = head.str();
  const std::uint32_t crc = lwpr_crc32(bytes, crc_of(h));
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) throw LwprFileError(path + ": cannot open for writing");
  f << h << "crc32 " << hex8(crc) << '\n';
  f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  f.flush();
  if (!f) throw LwprFileError(path + ": write failed");
}

LwprDynamics load_lwpr_dynamics(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw LwprFileError(path + ": cannot open (missing file?)");
  auto bad = [&](const std::string& why) { return LwprFileError(path + ": " + why); };
  f.seekg(0, std::ios::end);
  const std::streamoff size = f.tellg();
  f.seekg(0, std::ios::beg);
  if (size < 0 || !f) throw bad("cannot determine the file size");
  if (static_cast<std::uint64_t>(size) > kMaxModelBytes + 4 * kMaxHeaderLine)
    throw bad("file of " + std::to_string(size) +
              " bytes is larger than any model this build reads");
  // The whole file, as it is: what is allocated is bounded by what is there.
  std::string file(static_cast<std::size_t>(size), '\0');
  f.read(file.data(), size);
  if (f.gcount() != size) throw bad("read error");

  std::size_t pos = 0;
  // The next header line (without its newline), or an error naming what was expected.
  auto line = [&](const char* what) {
    const std::size_t eol = file.find('\n', pos);
    if (eol == std::string::npos || eol - pos > kMaxHeaderLine)
      throw bad(std::string("missing '") + what + "' line (truncated or not a dynamics file)");
    std::string_view l(file.data() + pos, eol - pos);
    pos = eol + 1;
    return l;
  };
  auto value_of = [&](std::string_view l, std::string_view key) -> std::string_view {
    if (l.size() <= key.size() || l.substr(0, key.size()) != key || l[key.size()] != ' ')
      throw bad("expected a '" + std::string(key) + "' line, found '" + std::string(l) + "'");
    return l.substr(key.size() + 1);
  };
  auto number = [&](std::string_view v, const char* what, int base) {
    std::uint64_t n = 0;
    const auto r = std::from_chars(v.data(), v.data() + v.size(), n, base);
    if (r.ec != std::errc() || r.ptr != v.data() + v.size())
      throw bad(std::string("bad ") + what + " '" + std::string(v) + "'");
    return n;
  };

  const std::size_t magic_len = std::string_view(kMagic).size();
  if (file.compare(0, magic_len + 1, std::string(kMagic) + ' ') != 0)
    throw bad("not a pi2rh LWPR dynamics file");
  const std::uint64_t version = number(value_of(line("version"), kMagic), "format version", 10);
  if (version > static_cast<std::uint64_t>(kLwprDynamicsFileVersion)) {
    throw bad("format version " + std::to_string(version) + " is newer than this build reads (" +
              std::to_string(kLwprDynamicsFileVersion) + ")");
  }
  if (version < 2) {
    throw bad("format version " + std::to_string(version) +
              " keeps its header outside the checksum and is no longer read; retrain the model "
              "with this build (pi2rh train)");
  }
  const std::string_view inputs = value_of(line("inputs"), "inputs");
  if (value_of(line("outputs"), "outputs") != "xdd,ydd,zdd") throw bad("unexpected 'outputs' line");
  const std::uint64_t n = number(value_of(line("lwpr_bytes"), "lwpr_bytes"), "lwpr_bytes", 10);
  const std::size_t crc_line = pos;
  const std::string_view crc_hex = value_of(line("crc32"), "crc32");
  if (crc_hex.size() != 8) throw bad("bad crc32 '" + std::string(crc_hex) + "'");
  const std::uint32_t stored = static_cast<std::uint32_t>(number(crc_hex, "crc32", 16));
  // Bound the announced size by the sanity maximum and by the bytes that are there.
  const std::size_t left = file.size() - pos;
  if (n == 0 || n > kMaxModelBytes || n != left) {
    throw bad("header announces " + std::to_string(n) + " model bytes, the file holds " +
              std::to_string(left) + (n > left ? " (truncated)" : " (corrupt or trailing data)"));
  }
  const std::span<const std::uint8_t> model(
      reinterpret_cast<const std::uint8_t*>(file.data()) + pos, static_cast<std::size_t>(n));
  const std::uint32_t actual = lwpr_crc32(model, crc_of(std::string_view(file.data(), crc_line)));
  if (stored != actual)
    throw bad("checksum mismatch over the header and model (file changed or corrupt)");

  LwprDynamics d;
  try {
    d.inputs = parse_lwpr_inputs(std::string(inputs));
  } catch (const std::invalid_argument& e) {
    throw bad(e.what());
  }
  try {
    d.model = Lwpr::from_bytes(model);
  } catch (const std::exception& e) {
    throw bad(std::string("LWPR model: ") + e.what());
  }
  if (d.model.n_in() != d.inputs.n || d.model.n_out() != 3)
    throw bad("model dimensions do not match the header");
  return d;
}

LwprRolloutModel make_lwpr_rollout_model(const LwprDynamics& d, const QuadParams& params) {
  LwprRolloutModel r;
  std::string err;
  if (d.inputs.n <= 4) {
    r.flat4 = std::make_unique<LwprFlatQuad4>();
    if (export_lwpr_flat(d.model, *r.flat4, &err) != Status::kOk)
      throw std::runtime_error("LWPR export: " + err);
    r.model4 = LwprModel4{params, d.inputs, r.flat4.get()};
  } else {
    r.wide = true;
    r.flat8 = std::make_unique<LwprFlatQuad8>();
    if (export_lwpr_flat(d.model, *r.flat8, &err) != Status::kOk)
      throw std::runtime_error("LWPR export: " + err);
    r.model8 = LwprModel8{params, d.inputs, r.flat8.get()};
  }
  return r;
}

}  // namespace pi2rh
