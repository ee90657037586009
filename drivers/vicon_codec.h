// The Vicon Tracker "UDP Object Stream" datagram: parser and encoder. Pure (no sockets, no clock).
//
// Wire format (mocap-udp.md §1.2): little-endian, packed. uint32 FrameNumber @0, uint8
// ItemsInBlock @4, then items, each uint8 ItemID, uint16 ItemDataSize, ItemDataSize payload
// bytes. An object item (ItemID 0, ItemDataSize >= 72) carries char[24] name (NUL-padded), then
// float64 TransX/Y/Z in mm and float64 RotX/Y/Z in rad, Euler XYZ: R = Rx(RotX) Ry(RotY) Rz(RotZ).
// A datagram is a fixed "Data Block Size" of 256/512/1024 bytes, zero padded (§1.3).
//
// Parsing (§1.3, §5): items are walked by 3 + ItemDataSize, never by the datagram length; items
// with ItemID != 0 or ItemDataSize < 72 are skipped (and counted); every read is bounded by the
// received length. Names are trimmed at the first NUL (a 24-byte name has none). Objects are keyed
// by name, never by index (§1.4: the order changes when the set of tracked objects changes).
//
// Output frame and units: world frame as Vicon streams it (z up), metres; attitude in pi2rh's
// convention, roll phi, pitch theta, yaw psi with R = Rz(psi) Ry(theta) Rx(phi) (DESIGN.md),
// converted through the rotation matrix: roll, yaw in [-pi, pi], pitch in [-pi/2, pi/2]. At
// pitch +-pi/2 only roll - yaw (or roll + yaw) is defined; the split is arbitrary but R is exact.
//
// Real-time: every function here is noexcept, bounded (at most 255 items) and allocates nothing.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>
#include <type_traits>

#include "core/status.h"

namespace pi2rh::vicon {

inline constexpr std::size_t kHeaderBytes = 5;          // FrameNumber + ItemsInBlock (§1.2)
inline constexpr std::size_t kItemHeaderBytes = 3;      // ItemID + ItemDataSize (§1.2)
inline constexpr std::size_t kObjectPayloadBytes = 72;  // 24 + 6 x 8 (§1.2)
inline constexpr std::size_t kNameBytes = 24;           // ItemName (§1.2)
inline constexpr std::size_t kMaxDatagramBytes = 1024;  // largest Data Block Size (§1.3)
// floor((1024 - 5) / 75) = 13 objects fit the largest block (§1.3); an object item is >= 75 bytes.
inline constexpr int kMaxObjects =
    static_cast<int>((kMaxDatagramBytes - kHeaderBytes) / (kItemHeaderBytes + kObjectPayloadBytes));
static_assert(kMaxObjects == 13);

// Plausibility bounds (not from any source: a random float64 is finite ~99.9 % of the time, so a
// finiteness check alone lets most corrupt values through). No mocap volume is 1 km across, and
// an Euler decomposition never gives an angle beyond 2 pi.
inline constexpr double kMaxAbsTranslationMm = 1e6;
inline constexpr double kMaxAbsRotationRad = 8.0;

enum class ParseStatus : std::uint8_t {
  kOk = 0,     // well formed; objects[] holds every object item
  kTruncated,  // shorter than its header or its items say
  kOversized,  // longer than kMaxDatagramBytes
  kGarbage,    // an object item with a non-finite/implausible value or an empty/repeated name
};
std::string_view to_string(ParseStatus s) noexcept;

struct ViconObject {
  char name[kNameBytes + 1] = {};  // NUL-terminated copy of ItemName, trimmed at its first NUL
  std::uint8_t name_length = 0;
  double position_m[3] = {};
  double attitude_rad[3] = {};  // roll, pitch, yaw (Z-Y-X)

  std::string_view name_view() const noexcept { return {name, name_length}; }
};
static_assert(std::is_trivially_copyable_v<ViconObject>);

struct ViconDatagram {
  std::uint32_t frame_number = 0;
  int items_in_block = 0;  // ItemsInBlock as sent
  int skipped_items = 0;   // items that are not objects (ItemID != 0 or ItemDataSize < 72)
  int object_count = 0;    // valid entries of objects[]; 0 unless the parse returned kOk
  ViconObject objects[kMaxObjects];

  // The object of that name, or nullptr. Names compare byte for byte.
  const ViconObject* find(std::string_view name) const noexcept;
};
static_assert(std::is_trivially_copyable_v<ViconDatagram>);

// Parses one received datagram. On anything but kOk, out.object_count is 0 and the datagram must
// be dropped whole (a corrupt item makes its frame number untrustworthy too).
ParseStatus parse_datagram(std::span<const std::uint8_t> bytes, ViconDatagram& out) noexcept;

// One object to encode: position in metres, attitude roll, pitch, yaw (Z-Y-X) as in pi2rh.
struct ViconObjectPose {
  std::string_view name;  // 1..24 bytes, no NUL
  double position_m[3] = {};
  double attitude_rad[3] = {};
};

// Writes one datagram of exactly block_bytes (256, 512 or 1024, §1.3), zero padded, into out.
// kInvalidArgument (nothing usable written) when the block size is not one of those, out is
// smaller than it, the objects do not fit (3 @256, 6 @512, 13 @1024), or a name is empty, longer
// than 24 bytes or holds a NUL; kNonFinite when a value is not finite.
Status encode_datagram(std::uint32_t frame_number, std::span<const ViconObjectPose> objects,
                       std::size_t block_bytes, std::span<std::uint8_t> out) noexcept;

// The attitude conversions, exposed for the tests and the simulated sender.
// Vicon Euler XYZ (R = Rx(rx) Ry(ry) Rz(rz)) -> roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll)).
void vicon_xyz_to_rpy(const double rot_xyz[3], double rpy[3]) noexcept;
// roll, pitch, yaw (Z-Y-X) -> Vicon Euler XYZ; rx, rz in [-pi, pi], ry in [-pi/2, pi/2].
void rpy_to_vicon_xyz(const double rpy[3], double rot_xyz[3]) noexcept;

}  // namespace pi2rh::vicon
