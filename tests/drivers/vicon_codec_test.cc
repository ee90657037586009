// The Vicon UDP Object Stream codec against hand-built datagrams. Every datagram here is written
// byte by byte at the absolute offsets of the table in mocap-udp.md §1.2 (item k at 5 + 75k, name
// at 8 + 75k, TransX at 32 + 75k, ..., RotZ at 72 + 75k), never by the encoder; rotations are
// checked against Eigen's AngleAxis products, an independent construction.
#include "drivers/vicon_codec.h"

#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <vector>

#include <Eigen/Geometry>
#include <doctest/doctest.h>

namespace pi2rh::vicon {
namespace {

// memcpy of host values writes little-endian bytes only on a little-endian host.
static_assert(std::endian::native == std::endian::little, "the byte builders assume x86/ARM LE");

using Bytes = std::vector<std::uint8_t>;
constexpr double kPi = std::numbers::pi;

// Each writes sizeof(v) bytes at `at`; at() on the last byte keeps the builders in bounds.
template <class T>
void put(Bytes& b, std::size_t at, T v) {
  (void)b.at(at + sizeof(T) - 1);
  std::memcpy(&b[at], &v, sizeof(T));
}
void put_u16(Bytes& b, std::size_t at, std::uint16_t v) { put(b, at, v); }
void put_u32(Bytes& b, std::size_t at, std::uint32_t v) { put(b, at, v); }
void put_f64(Bytes& b, std::size_t at, double v) { put(b, at, v); }

struct RawObject {
  const char* name;
  double trans_mm[3];
  double rot_rad[3];
};

// Object item k at the documented absolute offsets (§1.2).
void put_object(Bytes& b, int k, const RawObject& o, std::uint16_t item_size = 72) {
  const std::size_t s = 75 * static_cast<std::size_t>(k);
  b.at(5 + s) = 0;  // ItemID
  put_u16(b, 6 + s, item_size);
  std::memcpy(&b.at(8 + s), o.name, std::strlen(o.name));
  put_f64(b, 32 + s, o.trans_mm[0]);
  put_f64(b, 40 + s, o.trans_mm[1]);
  put_f64(b, 48 + s, o.trans_mm[2]);
  put_f64(b, 56 + s, o.rot_rad[0]);
  put_f64(b, 64 + s, o.rot_rad[1]);
  put_f64(b, 72 + s, o.rot_rad[2]);
}

Bytes datagram(std::size_t size, std::uint32_t frame, std::uint8_t items) {
  Bytes b(size, 0);
  put_u32(b, 0, frame);
  b.at(4) = items;
  return b;
}

ParseStatus parse(const Bytes& b, ViconDatagram& d) { return parse_datagram(b, d); }

Eigen::Matrix3d vicon_matrix(const double r[3]) {
  using Eigen::AngleAxisd;
  using Eigen::Vector3d;
  return (AngleAxisd(r[0], Vector3d::UnitX()) * AngleAxisd(r[1], Vector3d::UnitY()) *
          AngleAxisd(r[2], Vector3d::UnitZ()))
      .toRotationMatrix();
}
Eigen::Matrix3d zyx_matrix(const double rpy[3]) {
  using Eigen::AngleAxisd;
  using Eigen::Vector3d;
  return (AngleAxisd(rpy[2], Vector3d::UnitZ()) * AngleAxisd(rpy[1], Vector3d::UnitY()) *
          AngleAxisd(rpy[0], Vector3d::UnitX()))
      .toRotationMatrix();
}

// Products of three rotations in double: entries good to a few ulp of 1; 1e-12 leaves ~100x room
// and still catches any wrong branch or formula (those are off by O(1) or by the angle error).
constexpr double kMatrixTol = 1e-12;
// mm -> m is one correctly rounded division: the result is within an ulp of the literal.
constexpr double kMetreTol = 1e-15;

}  // namespace

TEST_CASE("one object: frame number, name, mm to m, zero rotation") {
  Bytes b = datagram(256, 0xDEADBEEFu, 1);  // > 2^31: a signed parse would go negative (§1.4)
  put_object(b, 0, {"cf1", {1234.5, -250.0, 1000.25}, {0, 0, 0}});
  ViconDatagram d;
  REQUIRE(parse(b, d) == ParseStatus::kOk);
  CHECK(d.frame_number == 3735928559u);
  CHECK(d.items_in_block == 1);
  CHECK(d.skipped_items == 0);
  REQUIRE(d.object_count == 1);
  CHECK(d.objects[0].name_view() == "cf1");
  CHECK(std::string_view(d.objects[0].name) == "cf1");  // NUL-terminated copy
  CHECK(d.objects[0].position_m[0] == doctest::Approx(1.2345).epsilon(kMetreTol));
  CHECK(d.objects[0].position_m[1] == doctest::Approx(-0.25).epsilon(kMetreTol));
  CHECK(d.objects[0].position_m[2] == doctest::Approx(1.00025).epsilon(kMetreTol));
  for (double a : d.objects[0].attitude_rad) CHECK(a == 0.0);
  CHECK(d.find("cf1") == &d.objects[0]);
  CHECK(d.find("cf") == nullptr);
  CHECK(d.find("cf1 ") == nullptr);
}

TEST_CASE("several objects are picked by name; each name is read at its own item's offset") {
  // A decoder that reads the name at bytes 8..32 for every item (§1.4) calls all three "wand".
  const RawObject wand{"wand", {-1000.0, 2000.0, 30.0}, {0.1, 0, 0}};
  const RawObject cf1{"cf1", {10.0, 20.0, 300.0}, {0, 0.2, 0}};
  const RawObject cf2{"cf2", {-5.0, -6.0, 700.0}, {0, 0, -0.3}};
  Bytes b = datagram(256, 7, 3);
  put_object(b, 0, wand);
  put_object(b, 1, cf1);
  put_object(b, 2, cf2);
  ViconDatagram d;
  REQUIRE(parse(b, d) == ParseStatus::kOk);
  REQUIRE(d.object_count == 3);
  CHECK(d.objects[0].name_view() == "wand");
  CHECK(d.objects[1].name_view() == "cf1");
  CHECK(d.objects[2].name_view() == "cf2");
  const ViconObject* o = d.find("cf1");
  REQUIRE(o != nullptr);
  CHECK(o->position_m[0] == doctest::Approx(0.010).epsilon(kMetreTol));
  CHECK(o->position_m[1] == doctest::Approx(0.020).epsilon(kMetreTol));
  CHECK(o->position_m[2] == doctest::Approx(0.300).epsilon(kMetreTol));
  CHECK(o->attitude_rad[1] == doctest::Approx(0.2).epsilon(1e-15));  // pure RotY is pitch
  o = d.find("cf2");
  REQUIRE(o != nullptr);
  CHECK(o->position_m[2] == doctest::Approx(0.700).epsilon(kMetreTol));
  CHECK(o->attitude_rad[2] == doctest::Approx(-0.3).epsilon(1e-15));  // pure RotZ is yaw
  o = d.find("wand");
  REQUIRE(o != nullptr);
  CHECK(o->position_m[0] == doctest::Approx(-1.0).epsilon(kMetreTol));
  CHECK(o->attitude_rad[0] == doctest::Approx(0.1).epsilon(1e-15));  // pure RotX is roll

  // The same objects in another order (§1.4: order changes with the tracked set): same by name.
  Bytes c = datagram(256, 8, 3);
  put_object(c, 0, cf2);
  put_object(c, 1, wand);
  put_object(c, 2, cf1);
  ViconDatagram e;
  REQUIRE(parse(c, e) == ParseStatus::kOk);
  REQUIRE(e.find("cf1") != nullptr);
  CHECK(e.find("cf1")->position_m[2] == doctest::Approx(0.300).epsilon(kMetreTol));
  CHECK(e.find("wand")->position_m[0] == doctest::Approx(-1.0).epsilon(kMetreTol));
}

TEST_CASE("thirteen objects fill a 1024-byte block") {
  Bytes b = datagram(1024, 1, 13);
  const char* names[13] = {"o0", "o1", "o2", "o3",  "o4",  "o5", "o6",
                           "o7", "o8", "o9", "o10", "o11", "o12"};
  for (int k = 0; k < 13; ++k) put_object(b, k, {names[k], {100.0 * k, 0, 0}, {0, 0, 0}});
  ViconDatagram d;
  REQUIRE(parse(b, d) == ParseStatus::kOk);
  REQUIRE(d.object_count == 13);
  CHECK(d.find("o12")->position_m[0] == doctest::Approx(1.2).epsilon(kMetreTol));
}

TEST_CASE("names: trimmed at the first NUL, a 24-byte name has none") {
  Bytes b = datagram(256, 1, 2);
  put_object(b, 0, {"abcdefghijklmnopqrstuvwx", {1, 2, 3}, {0, 0, 0}});  // 24 bytes, no NUL
  put_object(b, 1, {"cf1", {4, 5, 6}, {0, 0, 0}});
  b.at(75 + 8 + 4) = 'Z';  // bytes after the NUL are padding, not name
  ViconDatagram d;
  REQUIRE(parse(b, d) == ParseStatus::kOk);
  REQUIRE(d.object_count == 2);
  CHECK(d.objects[0].name_view() == "abcdefghijklmnopqrstuvwx");
  CHECK(d.objects[0].name_length == 24);
  CHECK(d.objects[1].name_view() == "cf1");
  // The 24-byte name did not run into TransX (4 mm -> 0.001 m would be read as name bytes).
  CHECK(d.objects[0].position_m[0] == doctest::Approx(0.001).epsilon(kMetreTol));
}

TEST_CASE("items are walked by 3 + ItemDataSize; non-objects and short items are skipped") {
  // Item 0: ItemID 1 (not an object), size 72. Item 1: ItemID 0 but size 10 (too short for an
  // object). Item 2: an object of size 80 (8 extra bytes). Item 3: an object.
  Bytes b(5 + 75 + 13 + 83 + 75, 0);
  put_u32(b, 0, 42);
  b[4] = 4;
  std::size_t at = 5;
  b[at] = 1;
  put_u16(b, at + 1, 72);
  std::memcpy(&b[at + 3], "notme", 5);
  at += 75;
  b[at] = 0;
  put_u16(b, at + 1, 10);
  at += 13;
  b[at] = 0;
  put_u16(b, at + 1, 80);
  std::memcpy(&b[at + 3], "big", 3);
  put_f64(b, at + 3 + 24, 500.0);
  put_f64(b, at + 3 + 72, 1e300);  // the 8 extra bytes: not read as a value
  at += 83;
  b[at] = 0;
  put_u16(b, at + 1, 72);
  std::memcpy(&b[at + 3], "last", 4);
  put_f64(b, at + 3 + 40, -123.0);  // TransZ
  ViconDatagram d;
  REQUIRE(parse(b, d) == ParseStatus::kOk);
  CHECK(d.items_in_block == 4);
  CHECK(d.skipped_items == 2);
  REQUIRE(d.object_count == 2);
  CHECK(d.find("notme") == nullptr);
  CHECK(d.find("big")->position_m[0] == doctest::Approx(0.5).epsilon(kMetreTol));
  CHECK(d.find("last")->position_m[2] == doctest::Approx(-0.123).epsilon(kMetreTol));
}

TEST_CASE("zero items is a well-formed, empty frame; the padding is never read as items") {
  Bytes b = datagram(256, 9, 0);
  b[5] = 0;
  put_u16(b, 6, 72);  // an item-shaped tail after ItemsInBlock = 0
  std::memcpy(&b[8], "ghost", 5);
  ViconDatagram d;
  REQUIRE(parse(b, d) == ParseStatus::kOk);
  CHECK(d.frame_number == 9);
  CHECK(d.object_count == 0);
  CHECK(d.find("ghost") == nullptr);
}

TEST_CASE("truncated: shorter than the header or than the items say") {
  ViconDatagram d;
  CHECK(parse(Bytes{}, d) == ParseStatus::kTruncated);
  CHECK(parse(Bytes{1, 0, 0, 0}, d) == ParseStatus::kTruncated);
  CHECK(parse(Bytes{1, 0, 0, 0, 0}, d) == ParseStatus::kOk);  // 5 bytes, no items (§5.1)

  // Exactly one object and no padding: 80 bytes is well formed; every shorter cut is not.
  Bytes full = datagram(80, 3, 1);
  put_object(full, 0, {"cf1", {1, 2, 3}, {0, 0, 0}});
  REQUIRE(parse(full, d) == ParseStatus::kOk);
  for (std::size_t len : {5u, 6u, 7u, 8u, 50u, 79u}) {
    CAPTURE(len);
    const Bytes cut(full.begin(), full.begin() + static_cast<std::ptrdiff_t>(len));
    CHECK(parse(cut, d) == ParseStatus::kTruncated);
    CHECK(d.object_count == 0);
  }
  // ItemsInBlock says 2, one item's bytes present, the rest zero padding too short for another.
  Bytes two = datagram(5 + 75 + 2, 3, 2);
  put_object(two, 0, {"cf1", {1, 2, 3}, {0, 0, 0}});
  CHECK(parse(two, d) == ParseStatus::kTruncated);
  CHECK(d.object_count == 0);  // the complete first item is not handed out either
  // An ItemDataSize beyond the datagram.
  Bytes big = datagram(256, 3, 1);
  put_object(big, 0, {"cf1", {1, 2, 3}, {0, 0, 0}}, 0xFFFF);
  CHECK(parse(big, d) == ParseStatus::kTruncated);
  // 14 items claimed in 1024 bytes after 13 objects (ending at 980): the zero padding reads as
  // an item of ItemDataSize 0, which is skipped; one claiming 72 bytes runs past the end.
  Bytes many = datagram(1024, 3, 14);
  const char* names[13] = {"a", "b", "c", "d", "e", "f", "g", "h", "i", "j", "k", "l", "m"};
  for (int k = 0; k < 13; ++k) put_object(many, k, {names[k], {0, 0, 0}, {0, 0, 0}});
  REQUIRE(parse(many, d) == ParseStatus::kOk);
  CHECK(d.object_count == 13);
  CHECK(d.skipped_items == 1);
  put_u16(many, 981, 72);
  CHECK(parse(many, d) == ParseStatus::kTruncated);
}

TEST_CASE("oversized: longer than 1024 bytes") {
  Bytes b = datagram(1025, 1, 1);
  put_object(b, 0, {"cf1", {1, 2, 3}, {0, 0, 0}});
  ViconDatagram d;
  CHECK(parse(b, d) == ParseStatus::kOversized);
  CHECK(d.object_count == 0);
  b.resize(1024);
  CHECK(parse(b, d) == ParseStatus::kOk);
}

TEST_CASE("garbage: non-finite or implausible values and bad names refuse the whole datagram") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  struct Case {
    const char* what;
    RawObject bad;
  };
  const Case cases[] = {
      {"NaN TransY", {"cf2", {1, nan, 3}, {0, 0, 0}}},
      {"-Inf TransZ", {"cf2", {1, 2, -inf}, {0, 0, 0}}},
      {"Inf RotZ", {"cf2", {1, 2, 3}, {0, 0, inf}}},
      {"NaN RotX", {"cf2", {1, 2, 3}, {nan, 0, 0}}},
      {"2 km TransX", {"cf2", {2e6, 2, 3}, {0, 0, 0}}},
      {"100 rad RotY", {"cf2", {1, 2, 3}, {0, 100.0, 0}}},
      {"empty name", {"", {1, 2, 3}, {0, 0, 0}}},
      {"repeated name", {"cf1", {1, 2, 3}, {0, 0, 0}}},
  };
  for (const Case& c : cases) {
    CAPTURE(c.what);
    Bytes b = datagram(256, 5, 2);
    put_object(b, 0, {"cf1", {1, 2, 3}, {0, 0, 0}});  // a good item before the bad one
    put_object(b, 1, c.bad);
    ViconDatagram d;
    CHECK(parse(b, d) == ParseStatus::kGarbage);
    CHECK(d.object_count == 0);
    CHECK(d.find("cf1") == nullptr);
  }
  // Just inside the bounds is fine: 999 m and 7.9 rad.
  Bytes b = datagram(256, 5, 1);
  put_object(b, 0, {"cf1", {999e3, -999e3, 0}, {7.9, -7.9, 7.9}});
  ViconDatagram d;
  CHECK(parse(b, d) == ParseStatus::kOk);
}

TEST_CASE("rotation: single axes and a product worked by hand") {
  double rpy[3];
  const double rx[3] = {0.7, 0, 0};
  vicon_xyz_to_rpy(rx, rpy);
  CHECK(rpy[0] == doctest::Approx(0.7).epsilon(1e-15));
  CHECK(std::abs(rpy[1]) < 1e-15);
  CHECK(std::abs(rpy[2]) < 1e-15);
  const double rz[3] = {0, 0, -2.5};
  vicon_xyz_to_rpy(rz, rpy);
  CHECK(std::abs(rpy[0]) < 1e-15);
  CHECK(std::abs(rpy[1]) < 1e-15);
  CHECK(rpy[2] == doctest::Approx(-2.5).epsilon(1e-15));
  // Rx(90) Ry(90) = [[0,0,1],[1,0,0],[0,1,0]] = Rz(90) Rx(90): roll 90, pitch 0, yaw 90.
  const double r90[3] = {kPi / 2, kPi / 2, 0};
  vicon_xyz_to_rpy(r90, rpy);
  CHECK(rpy[0] == doctest::Approx(kPi / 2).epsilon(1e-14));
  CHECK(std::abs(rpy[1]) < 1e-14);
  CHECK(rpy[2] == doctest::Approx(kPi / 2).epsilon(1e-14));
  // Back: single axes map to single axes.
  double xyz[3];
  const double pitch_only[3] = {0, -1.1, 0};
  rpy_to_vicon_xyz(pitch_only, xyz);
  CHECK(std::abs(xyz[0]) < 1e-15);
  CHECK(xyz[1] == doctest::Approx(-1.1).epsilon(1e-15));
  CHECK(std::abs(xyz[2]) < 1e-15);
  const double yaw_only[3] = {0, 0, 3.0};
  rpy_to_vicon_xyz(yaw_only, xyz);
  CHECK(std::abs(xyz[0]) < 1e-15);
  CHECK(std::abs(xyz[1]) < 1e-15);
  CHECK(xyz[2] == doctest::Approx(3.0).epsilon(1e-15));
}

TEST_CASE("rotation: Vicon XYZ -> Z-Y-X gives the same matrix as Eigen, gimbal edges included") {
  const double h = kPi / 2;
  // Pitch (RotY) near and at +-90 degrees, where roll and yaw couple.
  const double pitches[] = {0.0,      0.3, -1.2, h - 1e-3, -(h - 1e-3), h - 1e-6,
                            h - 1e-9, h,   -h,   h + 1e-9, -(h - 1e-9), 2.0,
                            -2.9,     kPi, -kPi, h + 0.5};
  const double others[] = {0.0, 0.4, -0.9, 1.7, -2.6, 3.1, kPi, -kPi};
  int n = 0;
  for (double ry : pitches) {
    for (double rx : others) {
      for (double rz : others) {
        const double v[3] = {rx, ry, rz};
        double rpy[3];
        vicon_xyz_to_rpy(v, rpy);
        CAPTURE(rx);
        CAPTURE(ry);
        CAPTURE(rz);
        CHECK((zyx_matrix(rpy) - vicon_matrix(v)).cwiseAbs().maxCoeff() < kMatrixTol);
        CHECK(std::abs(rpy[0]) <= kPi);
        CHECK(std::abs(rpy[1]) <= h);
        CHECK(std::abs(rpy[2]) <= kPi);
        ++n;
      }
    }
  }
  CHECK(n == 16 * 8 * 8);
}

TEST_CASE("rotation: Z-Y-X -> Vicon XYZ gives the same matrix as Eigen, gimbal edges included") {
  const double h = kPi / 2;
  const double pitches[] = {0.0, 0.3, -1.2, h - 1e-3, -(h - 1e-3), h - 1e-7, h, -h, -(h - 1e-9)};
  const double others[] = {0.0, 0.4, -0.9, 1.7, -2.6, 3.1, kPi};
  for (double pitch : pitches) {
    for (double roll : others) {
      for (double yaw : others) {
        const double rpy[3] = {roll, pitch, yaw};
        double xyz[3];
        rpy_to_vicon_xyz(rpy, xyz);
        CAPTURE(roll);
        CAPTURE(pitch);
        CAPTURE(yaw);
        CHECK((vicon_matrix(xyz) - zyx_matrix(rpy)).cwiseAbs().maxCoeff() < kMatrixTol);
        CHECK(std::abs(xyz[1]) <= h);
      }
    }
  }
}

TEST_CASE("rotation through the parser: the bytes' RotX/Y/Z become our roll, pitch, yaw") {
  Bytes b = datagram(256, 11, 1);
  put_object(b, 0, {"cf1", {0, 0, 0}, {0.3, -0.4, 2.0}});
  ViconDatagram d;
  REQUIRE(parse(b, d) == ParseStatus::kOk);
  const double v[3] = {0.3, -0.4, 2.0};
  CHECK((zyx_matrix(d.objects[0].attitude_rad) - vicon_matrix(v)).cwiseAbs().maxCoeff() <
        kMatrixTol);
  // Not the same angles: a parser that copied RotX/Y/Z as roll/pitch/yaw would fail here.
  CHECK(std::abs(d.objects[0].attitude_rad[0] - 0.3) > 0.05);
}

TEST_CASE("encoder: the bytes land at the documented offsets, zero padded to the block") {
  ViconObjectPose poses[2];
  poses[0].name = "wand";
  poses[0].position_m[0] = 1.5;
  poses[1].name = "cf1";
  poses[1].position_m[0] = -0.25;
  poses[1].position_m[1] = 0.125;
  poses[1].position_m[2] = 2.0;
  poses[1].attitude_rad[1] = 0.5;  // pure pitch is pure RotY
  Bytes out(600, 0xAA);
  REQUIRE(encode_datagram(0x80000001u, poses, 512, out) == Status::kOk);
  CHECK(out[0] == 0x01);
  CHECK(out[1] == 0x00);
  CHECK(out[2] == 0x00);
  CHECK(out[3] == 0x80);
  CHECK(out[4] == 2);
  CHECK(out[5 + 75] == 0);   // ItemID of item 1
  CHECK(out[6 + 75] == 72);  // ItemDataSize, LE
  CHECK(out[7 + 75] == 0);
  CHECK(std::memcmp(&out[8 + 75], "cf1\0\0", 5) == 0);
  double v = 0;
  std::memcpy(&v, &out[32 + 75], 8);
  CHECK(v == doctest::Approx(-250.0).epsilon(1e-15));  // mm
  std::memcpy(&v, &out[40 + 75], 8);
  CHECK(v == doctest::Approx(125.0).epsilon(1e-15));
  std::memcpy(&v, &out[48 + 75], 8);
  CHECK(v == doctest::Approx(2000.0).epsilon(1e-15));
  std::memcpy(&v, &out[64 + 75], 8);
  CHECK(v == doctest::Approx(0.5).epsilon(1e-15));  // RotY
  std::memcpy(&v, &out[32], 8);
  CHECK(v == doctest::Approx(1500.0).epsilon(1e-15));
  bool padding_zero = true;
  for (std::size_t i = 5 + 2 * 75; i < 512; ++i) padding_zero = padding_zero && out[i] == 0;
  CHECK(padding_zero);
  CHECK(out[512] == 0xAA);  // nothing written past the block
}

TEST_CASE("encoder: refuses what does not fit or is not valid") {
  Bytes out(1024);
  ViconObjectPose p[4];
  for (int i = 0; i < 4; ++i) p[i].name = "x";
  CHECK(encode_datagram(1, {p, 3}, 256, out) == Status::kOk);
  CHECK(encode_datagram(1, {p, 4}, 256, out) == Status::kInvalidArgument);  // 3 fit in 256
  CHECK(encode_datagram(1, {p, 1}, 300, out) == Status::kInvalidArgument);
  CHECK(encode_datagram(1, {p, 1}, 1024, {out.data(), 1023}) == Status::kInvalidArgument);
  p[0].name = "abcdefghijklmnopqrstuvwxy";  // 25 bytes
  CHECK(encode_datagram(1, {p, 1}, 256, out) == Status::kInvalidArgument);
  p[0].name = std::string_view("a\0b", 3);
  CHECK(encode_datagram(1, {p, 1}, 256, out) == Status::kInvalidArgument);
  p[0].name = "";
  CHECK(encode_datagram(1, {p, 1}, 256, out) == Status::kInvalidArgument);
  p[0].name = "ok";
  p[0].attitude_rad[2] = std::numeric_limits<double>::quiet_NaN();
  CHECK(encode_datagram(1, {p, 1}, 256, out) == Status::kNonFinite);
}

TEST_CASE("encoder -> parser round trip (an extra check; the parser is tested by hand above)") {
  ViconObjectPose p[3];
  p[0].name = "cf1";
  p[1].name = "wand";
  p[2].name = "abcdefghijklmnopqrstuvwx";
  const double pos[3][3] = {{0.1, -2.0, 1.25}, {3.0, 0.0, -0.5}, {-7.5, 8.25, 0.001}};
  const double att[3][3] = {{0.1, -0.2, 3.0}, {-1.0, 1.5, -2.0}, {0.0, -1.5707, 0.0}};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      p[i].position_m[j] = pos[i][j];
      p[i].attitude_rad[j] = att[i][j];
    }
  }
  Bytes out(256);
  REQUIRE(encode_datagram(4'000'000'000u, p, 256, out) == Status::kOk);
  ViconDatagram d;
  REQUIRE(parse(out, d) == ParseStatus::kOk);
  CHECK(d.frame_number == 4'000'000'000u);
  REQUIRE(d.object_count == 3);
  for (int i = 0; i < 3; ++i) {
    const ViconObject* o = d.find(p[i].name);
    REQUIRE(o != nullptr);
    for (int j = 0; j < 3; ++j) {
      CHECK(o->position_m[j] == doctest::Approx(pos[i][j]).epsilon(1e-14));
      // |pitch| < pi/2 everywhere here, so Z-Y-X angles are unique and come back.
      CHECK(o->attitude_rad[j] == doctest::Approx(att[i][j]).epsilon(1e-12));
    }
  }
}

}  // namespace pi2rh::vicon
