// LWPR model files (binary and text): exact round trips, the documented layout, and refusal of
// damaged, foreign, newer or crafted files (with bounded allocation).
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <new>
#include <sstream>
#include <string>
#include <vector>

#include <doctest/doctest.h>

#include "learning/lwpr.h"
#include "tests/learning/alloc_probe.h"
#include "tests/learning/lwpr_test_util.h"

namespace pi2rh {
namespace {

using namespace pi2rh::test;  // NOLINT(google-build-using-namespace): test helpers

struct FileCase {
  const char* name;
  LwprConfig cfg;
};

std::vector<FileCase> file_cases() {
  std::vector<FileCase> v;
  LwprConfig a = cross_config();
  a.n_out = 2;
  a.norm_out = {1.0, 4.0};
  v.push_back({"diag gaussian 2 outputs", a});
  LwprConfig b = cross_config();
  b.diag_only = false;
  b.meta = true;
  b.init_D_full = {30.0, 5.0, 5.0, 20.0};
  b.norm_in = {0.5, 2.0};
  v.push_back({"full D meta", b});
  LwprConfig c = cross_config();
  c.kernel = LwprKernel::kBisquare;
  c.w_prune = 0.8;
  c.prune_rule = LwprPruneRule::kWider;
  v.push_back({"bisquare with pruning (wider removed)", c});
  return v;
}

void check_same_predictions(const Lwpr& a, const Lwpr& b) {
  std::vector<LwprPrediction> pa(static_cast<std::size_t>(a.n_out())), pb(pa.size());
  for (const auto& x : random_points(300, 2, -1.2, 1.2, 21)) {
    REQUIRE(a.predict(x, pa) == Status::kOk);
    REQUIRE(b.predict(x, pb) == Status::kOk);
    for (std::size_t o = 0; o < pa.size(); ++o) {
      CHECK(same_bits(pa[o].mean, pb[o].mean));
      CHECK(same_bits(pa[o].conf, pb[o].conf));
      CHECK(same_bits(pa[o].variance, pb[o].variance));
    }
  }
}

TEST_CASE("binary and text files round-trip exactly") {
  for (const FileCase& fc : file_cases()) {
    CAPTURE(fc.name);
    Lwpr m = make_model(fc.cfg);
    train_cross(m, 3000, 2);
    REQUIRE(m.num_rfs_total() > 3);

    const auto bin = temp_path("roundtrip.bin");
    m.save_binary(bin.string());
    Lwpr b = Lwpr::load_binary(bin.string());
    CHECK(b.same_state(m));
    check_same_predictions(m, b);
    std::filesystem::remove(bin);

    const auto txt = temp_path("roundtrip.txt");
    m.save_text(txt.string());
    Lwpr t = Lwpr::load_text(txt.string());
    CHECK(t.same_state(m));
    check_same_predictions(m, t);
    std::filesystem::remove(txt);

    CHECK(b.config().w_prune == fc.cfg.w_prune);
    CHECK(b.config().prune_rule == fc.cfg.prune_rule);
    CHECK(t.config().prune_rule == fc.cfg.prune_rule);
    CHECK(b.config().kernel == fc.cfg.kernel);
    CHECK(b.n_data() == m.n_data());

    // Training continues identically from a loaded model: nothing was lost or left stale.
    train_cross(m, 500, 3);
    train_cross(b, 500, 3);
    train_cross(t, 500, 3);
    CHECK(b.same_state(m));
    CHECK(t.same_state(m));
  }
}

TEST_CASE("binary format is little-endian with the documented header") {
  Lwpr m = make_model(cross_config());
  train_cross(m, 100, 1);
  const std::vector<std::uint8_t> bytes = m.to_bytes();
  REQUIRE(bytes.size() > 28);
  CHECK(std::memcmp(bytes.data(), "PI2RHLWP", 8) == 0);
  CHECK(bytes[8] == Lwpr::kBinaryVersion);  // u32 version, least significant byte first
  CHECK(bytes[9] == 0);
  CHECK(bytes[24] == 2);  // first payload field: n_in = 2 as a little-endian u32
  CHECK(bytes[25] == 0);
  std::uint64_t payload = 0;
  for (int i = 0; i < 8; ++i)
    payload |= static_cast<std::uint64_t>(bytes[16 + static_cast<std::size_t>(i)]) << (8 * i);
  CHECK(payload + 28 == bytes.size());
}

TEST_CASE("corrupt, truncated, foreign and newer files are rejected with a message") {
  Lwpr m = make_model(cross_config());
  train_cross(m, 1000, 1);
  const std::vector<std::uint8_t> good = m.to_bytes();
  REQUIRE_NOTHROW((void)Lwpr::from_bytes(good));

  auto rejects = [](std::vector<std::uint8_t> bytes, const char* needle) {
    const std::string e = error_of([&] { (void)Lwpr::from_bytes(bytes); });
    CAPTURE(e);
    CHECK_FALSE(e.empty());
    CHECK(e.find(needle) != std::string::npos);
  };
  SUBCASE("truncated") {
    rejects(std::vector<std::uint8_t>(good.begin(), good.end() - 100), "truncated");
    rejects(std::vector<std::uint8_t>(good.begin(), good.begin() + 20), "truncated");
    rejects(std::vector<std::uint8_t>(good.begin(), good.begin() + 3), "truncated");
    rejects({}, "truncated");
  }
  SUBCASE("trailing data") {
    std::vector<std::uint8_t> b = good;
    b.push_back(0);
    rejects(b, "trailing");
  }
  SUBCASE("one flipped bit anywhere in the payload") {
    for (std::size_t pos : {std::size_t{30}, good.size() / 2, good.size() - 10}) {
      std::vector<std::uint8_t> b = good;
      b[pos] ^= 0x10;
      rejects(b, "checksum");
    }
  }
  SUBCASE("wrong magic") {
    std::vector<std::uint8_t> b = good;
    b[0] = 'X';
    rejects(b, "magic");
  }
  SUBCASE("newer version") {
    std::vector<std::uint8_t> b = good;
    b[8] = Lwpr::kBinaryVersion + 1;
    rejects(b, "newer");
  }
  SUBCASE("consistent checksum but impossible contents") {
    // n_in = 99 with a recomputed CRC: the semantic checks catch it.
    std::vector<std::uint8_t> b(good.begin(), good.end() - 4);
    b[24] = 99;
    std::uint32_t c = 0xFFFFFFFFu;
    for (std::uint8_t byte : b) {
      c ^= byte;
      for (int k = 0; k < 8; ++k) c = (c & 1u) ? (0xEDB88320u ^ (c >> 1)) : (c >> 1);
    }
    c ^= 0xFFFFFFFFu;
    for (int i = 0; i < 4; ++i) b.push_back(static_cast<std::uint8_t>(c >> (8 * i)));
    rejects(b, "n_in");
  }
  SUBCASE("missing file") {
    const std::string e = error_of([] { (void)Lwpr::load_binary("/nonexistent/dir/model.bin"); });
    CHECK(e.find("cannot open") != std::string::npos);
  }
  SUBCASE("text: truncated, newer, garbled") {
    std::ostringstream os;
    m.write_text(os);
    const std::string text = os.str();
    auto text_rejects = [](const std::string& t, const char* needle) {
      std::istringstream is(t);
      const std::string e = error_of([&] { (void)Lwpr::read_text(is); });
      CAPTURE(e);
      CHECK_FALSE(e.empty());
      CHECK(e.find(needle) != std::string::npos);
    };
    {
      std::istringstream is(text);
      CHECK(Lwpr::read_text(is).same_state(m));
    }
    text_rejects(text.substr(0, text.size() / 2), "line");
    text_rejects(text.substr(0, text.size() - 4), "end");
    const std::string first = "pi2rh-lwpr-text " + std::to_string(Lwpr::kTextVersion) + "\n";
    REQUIRE(text.rfind(first, 0) == 0);
    std::string newer = text;
    newer.replace(0, first.size(), "pi2rh-lwpr-text 7\n");
    text_rejects(newer, "newer");
    std::string garbled = text;
    garbled.replace(garbled.find("w_gen 0.2"), 9, "w_gen 0.2x");
    text_rejects(garbled, "bad number");
    text_rejects("hello\n", "not a pi2rh");
  }
}

// CRC-32 (IEEE 802.3, reflected 0xEDB88320), written out here so that the crafted files below
// carry a valid checksum and reach the reader's count checks.
std::uint32_t crc32_of(const std::vector<std::uint8_t>& b) {
  std::uint32_t c = 0xFFFFFFFFu;
  for (std::uint8_t byte : b) {
    c ^= byte;
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? (0xEDB88320u ^ (c >> 1)) : (c >> 1);
  }
  return c ^ 0xFFFFFFFFu;
}

// An untrained one-output model's binary file ends with n_pruned (u64), n_rf (u32) and the CRC.
// Returns that file with n_rf replaced and the CRC recomputed.
std::vector<std::uint8_t> binary_with_rf_count(std::uint32_t n_rf) {
  const Lwpr empty = make_model(cross_config());
  std::vector<std::uint8_t> b = empty.to_bytes();
  b.resize(b.size() - 4);
  for (int i = 0; i < 4; ++i)
    b[b.size() - 4 + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(n_rf >> (8 * i));
  const std::uint32_t c = crc32_of(b);
  for (int i = 0; i < 4; ++i) b.push_back(static_cast<std::uint8_t>(c >> (8 * i)));
  return b;
}

TEST_CASE("a binary file announcing more RFs than its bytes hold is refused before allocating") {
  // 2^20 - 1 RFs (below the reader's sanity bound) in a file of a few hundred bytes. Each RF
  // takes at least 40 + 8 * 22 bytes in the file, so the payload holds none: a reader that checks
  // the count against the remaining bytes allocates about what an empty model needs (the file
  // size, the config vectors), far below one LwprRf per announced RF (64 MiB).
  const std::vector<std::uint8_t> crafted = binary_with_rf_count((1u << 20) - 1);
  REQUIRE_NOTHROW((void)Lwpr::from_bytes(binary_with_rf_count(0)));  // the layout is as assumed
  const AllocStats before = alloc_stats();
  std::string e;
  try {
    (void)Lwpr::from_bytes(crafted);
  } catch (const LwprFileError& err) {
    e = err.what();
  } catch (const std::bad_alloc&) {
    e = "bad_alloc";
  }
  const AllocStats used = alloc_since(before);
  CAPTURE(e);
  CAPTURE(used.bytes);
  CAPTURE(used.largest);
  CHECK(e.find("n_rf") != std::string::npos);
  CHECK(used.bytes < 64 * 1024);  // an empty model's parse; a per-RF allocation would be 64 MiB
}

TEST_CASE("a text file announcing a huge RF count is refused before allocating") {
  const Lwpr empty = make_model(cross_config());
  std::ostringstream os;
  empty.write_text(os);
  std::string text = os.str();
  const std::size_t at = text.find("n_rf 0\n");
  REQUIRE(at != std::string::npos);
  text.replace(at, 7, "n_rf 1000000\n");
  const AllocStats before = alloc_stats();
  std::string e;
  try {
    std::istringstream is(text);
    (void)Lwpr::read_text(is);
  } catch (const LwprFileError& err) {
    e = err.what();
  } catch (const std::bad_alloc&) {
    e = "bad_alloc";
  }
  const AllocStats used = alloc_since(before);
  CAPTURE(e);
  CAPTURE(used.bytes);
  CHECK(e.find("n_rf") != std::string::npos);
  CHECK(used.bytes < 256 * 1024);  // line buffers and tokens; 10^6 LwprRf would be 64 MB
}

// The payload offset of prune_rule: after the 24-byte header and six u32 (n_in ... update_D).
constexpr std::size_t kPruneRuleOffset = 24 + 6 * 4;

void put_u32(std::vector<std::uint8_t>& b, std::size_t at, std::uint32_t v) {
  for (int i = 0; i < 4; ++i)
    b[at + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(v >> (8 * i));
}

// Replaces the trailing CRC of a binary model file.
void reseal(std::vector<std::uint8_t>& b) {
  b.resize(b.size() - 4);
  const std::uint32_t c = crc32_of(b);
  b.resize(b.size() + 4);
  put_u32(b, b.size() - 4, c);
}

TEST_CASE("version-1 files (before prune_rule) still load, with the narrower-removal rule") {
  LwprConfig c = cross_config();
  c.w_prune = 0.5;
  c.prune_rule = LwprPruneRule::kWider;  // not what version 1 meant, so the fallback shows
  Lwpr m = make_model(c);
  train_cross(m, 2000, 3);
  const std::vector<std::uint8_t> v2 = m.to_bytes();
  REQUIRE(v2[kPruneRuleOffset] == static_cast<std::uint8_t>(LwprPruneRule::kWider));
  // Version 1 layout: the same without the prune_rule u32.
  std::vector<std::uint8_t> v1 = v2;
  v1.erase(v1.begin() + kPruneRuleOffset, v1.begin() + kPruneRuleOffset + 4);
  put_u32(v1, 8, 1);
  std::uint64_t payload = v1.size() - 28;
  for (int i = 0; i < 8; ++i)
    v1[16 + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(payload >> (8 * i));
  reseal(v1);
  const Lwpr old = Lwpr::from_bytes(v1);
  CHECK(old.config().prune_rule == LwprPruneRule::kNarrower);
  // Everything else as saved: the v2 bytes with the rule set to narrower.
  std::vector<std::uint8_t> expected = v2;
  put_u32(expected, kPruneRuleOffset, static_cast<std::uint32_t>(LwprPruneRule::kNarrower));
  reseal(expected);
  CHECK(old.to_bytes() == expected);

  std::ostringstream os;
  m.write_text(os);
  std::string text = os.str();
  const std::string first = "pi2rh-lwpr-text " + std::to_string(Lwpr::kTextVersion) + "\n";
  REQUIRE(text.rfind(first, 0) == 0);
  text.replace(0, first.size(), "pi2rh-lwpr-text 1\n");
  const std::size_t at = text.find("prune_rule 1\n");
  REQUIRE(at != std::string::npos);
  text.erase(at, 13);
  std::istringstream is(text);
  const Lwpr old_text = Lwpr::read_text(is);
  CHECK(old_text.config().prune_rule == LwprPruneRule::kNarrower);
  CHECK(old_text.to_bytes() == expected);
}

TEST_CASE(
    "a binary file announcing more outputs than its bytes hold is refused before allocating") {
  // n_out = 1024 (the sanity bound) in an empty one-output model's file: the payload cannot hold
  // 1024 norm_out values and 1024 output headers. A reader that checks the dimensions against
  // the bytes left refuses it before sizing anything by them.
  const Lwpr empty = make_model(cross_config());
  std::vector<std::uint8_t> b = empty.to_bytes();
  put_u32(b, 24 + 4, 1024);  // n_out, the second payload u32
  reseal(b);
  const AllocStats before = alloc_stats();
  const std::string e = error_of([&] { (void)Lwpr::from_bytes(b); });
  const AllocStats used = alloc_since(before);
  CAPTURE(e);
  CAPTURE(used.bytes);
  CHECK(e.find("n_out") != std::string::npos);
  CHECK(used.bytes < 4096);  // the error message; norm_out alone would be 8 kB
}

}  // namespace
}  // namespace pi2rh
