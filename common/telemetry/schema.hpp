#pragma once
// The recorder's view of idl/lmt.idl: for every topic, its members as typed columns, found
// generically. Member names come from the IDL text (embedded at build time); their types,
// offsets in the C struct and array lengths from the topic descriptor's serialiser program
// (m_ops) that idlc generated. The two are checked against each other, so a topic added to the
// IDL is recorded without code here, and a construct the recorder cannot store (sequence,
// union, nested struct) stops it at start-up with the topic and member named.
#include <dds/dds.h>

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace lmt::telemetry {

enum class Kind { Int, UInt, Real, Bool, Text, Enum };

/// The column after the members in every topic's table: the GUID (32 hex digits) of the DDS
/// writer the row came from, so that rows of a second writer (a forged stream) can be told
/// apart afterwards; NULL for a row with no DDS writer (lmt-sim --db).
inline constexpr const char* kWriterColumn = "_writer";

struct Field {
  std::string name;              ///< the IDL member name
  Kind kind = Kind::Int;
  std::size_t offset = 0;        ///< in the generated C struct
  std::size_t size = 0;          ///< bytes of one element (numbers, enums, booleans); a bounded
                                 ///< string (string<N>): N + 1, its char array in the sample (0: a char*)
  std::size_t count = 1;         ///< > 1: a fixed array, stored as name_0 .. name_{count-1}
  std::string enum_type;         ///< Kind::Enum: the IDL enum's name
  bool key = false;
  /// SQL column names of this member.
  std::vector<std::string> columns() const;
};

struct Enum {
  std::string name;
  std::vector<std::string> enumerators;  ///< in order: value i is enumerators[i]
  /// The enumerators without the prefix up to an underscore that they all share, as a person
  /// reads them (EVENT_INFO, EVENT_WARNING -> INFO, WARNING; MIRROR_SPINNING_UP -> SPINNING_UP).
  std::vector<std::string> names;
};

struct TopicSchema {
  std::string name;  ///< the topic's name on DDS = the IDL struct's name = the table's name
  const dds_topic_descriptor_t* descriptor = nullptr;
  std::vector<Field> fields;
  const Field* find(std::string_view member) const;
  /// Every SQL column: the members' in member order, then kWriterColumn.
  std::vector<std::string> columns() const;
  /// The members the recorder's seq check reads, as indices into fields (-1: none), found once.
  int seq = -1, mount_id = -1, track_id = -1, t_ns = -1;
};

/// Every topic of idl/lmt.idl in IDL order (built once; throws std::runtime_error naming the
/// topic and member when the IDL and a descriptor disagree or a construct is not supported).
const std::vector<TopicSchema>& topics();
/// The topic called `name`; ConfigError listing the known ones otherwise.
const TopicSchema& topic(std::string_view name);
/// Every enum of the IDL.
const std::vector<Enum>& enums();
const Enum* find_enum(std::string_view name);
/// Value `v` of IDL enum `enum_name` by its short name (Enum::names); `unknown` for a value the
/// IDL does not name (or an enum it does not have).
const char* enum_name(std::string_view enum_name, long long v, const char* unknown = "UNKNOWN");

/// Parses IDL text into structs and enums (the subset lmt.idl uses: one module, structs of
/// primitive members, fixed arrays, strings and bounded strings, enums, @key). Exposed for tests.
struct IdlMember {
  std::string type, name;
  std::size_t count = 1;
  std::size_t bound = 0;  ///< string<N>: N (0: unbounded, or not a string)
  bool key = false;
};
struct IdlStruct {
  std::string name;
  std::vector<IdlMember> members;
};
struct IdlFile {
  std::string module;
  std::vector<IdlStruct> structs;
  std::vector<Enum> enums;
};
IdlFile parse_idl(std::string_view text);

/// Builds one topic's schema from its IDL struct and its descriptor (exposed for tests).
TopicSchema build_schema(const IdlStruct& s, const dds_topic_descriptor_t& d, const std::vector<Enum>& enums);

}  // namespace lmt::telemetry
