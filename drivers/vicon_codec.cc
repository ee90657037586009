#include "drivers/vicon_codec.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

namespace pi2rh::vicon {
namespace {

// Offsets inside an object item's payload (mocap-udp.md §1.2: name @8, TransX @32 of item 0,
// which starts at 5 and has a 3-byte header).
constexpr std::size_t kNameOffset = 0;
constexpr std::size_t kTransOffset = kNameBytes;
constexpr std::size_t kRotOffset = kNameBytes + 3 * sizeof(double);
static_assert(kRotOffset + 3 * sizeof(double) == kObjectPayloadBytes);

// Little-endian loads and stores by bytes, so the code means the same on any host (§1.2).
std::uint16_t load_u16(const std::uint8_t* p) noexcept {
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}
std::uint32_t load_u32(const std::uint8_t* p) noexcept {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}
double load_f64(const std::uint8_t* p) noexcept {
  std::uint64_t u = 0;
  for (int i = 7; i >= 0; --i) u = (u << 8) | p[i];
  return std::bit_cast<double>(u);
}
void store_u16(std::uint8_t* p, std::uint16_t v) noexcept {
  p[0] = static_cast<std::uint8_t>(v);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
void store_u32(std::uint8_t* p, std::uint32_t v) noexcept {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
void store_f64(std::uint8_t* p, double v) noexcept {
  const auto u = std::bit_cast<std::uint64_t>(v);
  for (int i = 0; i < 8; ++i) p[i] = static_cast<std::uint8_t>(u >> (8 * i));
}

using Mat3 = double[3][3];

void mul(const Mat3 a, const Mat3 b, Mat3 c) noexcept {
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      c[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
    }
  }
}
void rot_x(double a, Mat3 r) noexcept {
  const double c = std::cos(a), s = std::sin(a);
  const double m[3][3] = {{1, 0, 0}, {0, c, -s}, {0, s, c}};
  std::memcpy(r, m, sizeof(m));
}
void rot_y(double a, Mat3 r) noexcept {
  const double c = std::cos(a), s = std::sin(a);
  const double m[3][3] = {{c, 0, s}, {0, 1, 0}, {-s, 0, c}};
  std::memcpy(r, m, sizeof(m));
}
void rot_z(double a, Mat3 r) noexcept {
  const double c = std::cos(a), s = std::sin(a);
  const double m[3][3] = {{c, -s, 0}, {s, c, 0}, {0, 0, 1}};
  std::memcpy(r, m, sizeof(m));
}
// r = A(a0) B(a1) C(a2) for the three elementary rotations given.
template <class A, class B, class C>
void compose(A fa, B fb, C fc, const double a[3], Mat3 r) noexcept {
  double ma[3][3], mb[3][3], mc[3][3], ab[3][3];
  fa(a[0], ma);
  fb(a[1], mb);
  fc(a[2], mc);
  mul(ma, mb, ab);
  mul(ab, mc, r);
}

bool plausible(const double trans_mm[3], const double rot_rad[3]) noexcept {
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(trans_mm[i]) || std::abs(trans_mm[i]) > kMaxAbsTranslationMm) return false;
    if (!std::isfinite(rot_rad[i]) || std::abs(rot_rad[i]) > kMaxAbsRotationRad) return false;
  }
  return true;
}

ParseStatus fail(ViconDatagram& out, ParseStatus s) noexcept {
  out.object_count = 0;
  return s;
}

}  // namespace

std::string_view to_string(ParseStatus s) noexcept {
  switch (s) {
    case ParseStatus::kOk: return "ok";
    case ParseStatus::kTruncated: return "truncated";
    case ParseStatus::kOversized: return "oversized";
    case ParseStatus::kGarbage: return "garbage";
  }
  return "unknown";
}

const ViconObject* ViconDatagram::find(std::string_view name) const noexcept {
  for (int i = 0; i < object_count; ++i) {
    if (objects[i].name_view() == name) return &objects[i];
  }
  return nullptr;
}

// R = Rz(yaw) Ry(pitch) Rx(roll): R20 = -sin(pitch), R21 = cos(pitch) sin(roll),
// R22 = cos(pitch) cos(roll), R10 = sin(yaw) cos(pitch), R00 = cos(yaw) cos(pitch). Yaw is then
// taken from the rows 0 and 1 with roll removed (sin(yaw) = s R02 - c R01, cos(yaw) = c R11 -
// s R12 for s, c = sin, cos of roll: expand the product), which stays exact at pitch +-pi/2 where
// R21 and R22 vanish and roll alone is noise.
void vicon_xyz_to_rpy(const double rot_xyz[3], double rpy[3]) noexcept {
  double r[3][3];
  compose(rot_x, rot_y, rot_z, rot_xyz, r);
  const double roll = std::atan2(r[2][1], r[2][2]);
  const double pitch = std::atan2(-r[2][0], std::hypot(r[2][1], r[2][2]));
  const double s = std::sin(roll), c = std::cos(roll);
  const double yaw = std::atan2(s * r[0][2] - c * r[0][1], c * r[1][1] - s * r[1][2]);
  rpy[0] = roll;
  rpy[1] = pitch;
  rpy[2] = yaw;
}

// R = Rx(a) Ry(b) Rz(c): R02 = sin b, R12 = -sin a cos b, R22 = cos a cos b. Then with a known,
// sin c = cos a R10 + sin a R20 and cos c = cos a R11 + sin a R21 (expand the product), exact at
// b = +-pi/2 as above.
void rpy_to_vicon_xyz(const double rpy[3], double rot_xyz[3]) noexcept {
  const double zyx[3] = {rpy[2], rpy[1], rpy[0]};
  double r[3][3];
  compose(rot_z, rot_y, rot_x, zyx, r);
  const double a = std::atan2(-r[1][2], r[2][2]);
  const double b = std::atan2(r[0][2], std::hypot(r[1][2], r[2][2]));
  const double s = std::sin(a), c = std::cos(a);
  const double cz = std::atan2(c * r[1][0] + s * r[2][0], c * r[1][1] + s * r[2][1]);
  rot_xyz[0] = a;
  rot_xyz[1] = b;
  rot_xyz[2] = cz;
}

ParseStatus parse_datagram(std::span<const std::uint8_t> bytes, ViconDatagram& out) noexcept {
  out.object_count = 0;
  out.skipped_items = 0;
  out.items_in_block = 0;
  out.frame_number = 0;
  const std::size_t n = bytes.size();
  if (n > kMaxDatagramBytes) return fail(out, ParseStatus::kOversized);
  if (n < kHeaderBytes) return fail(out, ParseStatus::kTruncated);
  const std::uint8_t* p = bytes.data();
  out.frame_number = load_u32(p);
  out.items_in_block = p[4];

  std::size_t offset = kHeaderBytes;
  for (int k = 0; k < out.items_in_block; ++k) {
    if (n - offset < kItemHeaderBytes) return fail(out, ParseStatus::kTruncated);
    const std::uint8_t item_id = p[offset];
    const std::size_t size = load_u16(p + offset + 1);
    const std::size_t payload = offset + kItemHeaderBytes;
    if (n - payload < size) return fail(out, ParseStatus::kTruncated);
    offset = payload + size;
    if (item_id != 0 || size < kObjectPayloadBytes) {
      ++out.skipped_items;
      continue;
    }
    // Cannot trigger with n <= 1024 (each object item takes >= 75 bytes); kept as the bound that
    // makes the write below safe on its own.
    if (out.object_count == kMaxObjects) return fail(out, ParseStatus::kGarbage);

    const std::uint8_t* item = p + payload;
    const auto* name = reinterpret_cast<const char*>(item + kNameOffset);
    const std::size_t name_length = std::find(name, name + kNameBytes, '\0') - name;
    double trans_mm[3], rot_rad[3];
    for (int i = 0; i < 3; ++i) {
      trans_mm[i] = load_f64(item + kTransOffset + 8 * i);
      rot_rad[i] = load_f64(item + kRotOffset + 8 * i);
    }
    if (name_length == 0 || !plausible(trans_mm, rot_rad)) {
      return fail(out, ParseStatus::kGarbage);
    }
    ViconObject& o = out.objects[out.object_count];
    std::memcpy(o.name, name, name_length);
    o.name[name_length] = '\0';
    o.name_length = static_cast<std::uint8_t>(name_length);
    if (out.find(o.name_view()) != nullptr) return fail(out, ParseStatus::kGarbage);
    for (int i = 0; i < 3; ++i) o.position_m[i] = trans_mm[i] / 1000.0;  // mm -> m (§1.2)
    vicon_xyz_to_rpy(rot_rad, o.attitude_rad);
    ++out.object_count;
  }
  return ParseStatus::kOk;
}

Status encode_datagram(std::uint32_t frame_number, std::span<const ViconObjectPose> objects,
                       std::size_t block_bytes, std::span<std::uint8_t> out) noexcept {
  if (block_bytes != 256 && block_bytes != 512 && block_bytes != 1024) {
    return Status::kInvalidArgument;
  }
  constexpr std::size_t kItemBytes = kItemHeaderBytes + kObjectPayloadBytes;
  if (out.size() < block_bytes || objects.size() > (block_bytes - kHeaderBytes) / kItemBytes) {
    return Status::kInvalidArgument;
  }
  for (const ViconObjectPose& o : objects) {
    if (o.name.empty() || o.name.size() > kNameBytes ||
        o.name.find('\0') != std::string_view::npos) {
      return Status::kInvalidArgument;
    }
    for (int i = 0; i < 3; ++i) {
      if (!std::isfinite(o.position_m[i]) || !std::isfinite(o.attitude_rad[i])) {
        return Status::kNonFinite;
      }
    }
  }
  std::uint8_t* p = out.data();
  std::memset(p, 0, block_bytes);
  store_u32(p, frame_number);
  p[4] = static_cast<std::uint8_t>(objects.size());
  std::size_t offset = kHeaderBytes;
  for (const ViconObjectPose& o : objects) {
    p[offset] = 0;  // ItemID: 0 = object
    store_u16(p + offset + 1, static_cast<std::uint16_t>(kObjectPayloadBytes));
    std::uint8_t* item = p + offset + kItemHeaderBytes;
    std::memcpy(item + kNameOffset, o.name.data(), o.name.size());
    double rot[3];
    rpy_to_vicon_xyz(o.attitude_rad, rot);
    for (int i = 0; i < 3; ++i) {
      store_f64(item + kTransOffset + 8 * i, o.position_m[i] * 1000.0);  // m -> mm
      store_f64(item + kRotOffset + 8 * i, rot[i]);
    }
    offset += kItemBytes;
  }
  return Status::kOk;
}

}  // namespace pi2rh::vicon
