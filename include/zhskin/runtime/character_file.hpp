// The runtime character file (docs/formats.md, "Runtime character file"): one character,
// validated on read.
#pragma once

#include <string>

#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/io.hpp"

namespace zhskin {

inline constexpr char kCharacterMagic[9] = "ZHSKCHAR";
// Version 2 (issue 24): the same layout as 1; what changed is the meaning of the rest
// geometry: it is the bind pose (skinning at rest_pose gives it back). Version 1 files are
// read as they are: their rest positions may carry a transform that their inverse binds fold
// back out (the importer's old convention), which skinning gets right at every pose.
inline constexpr std::uint32_t kCharacterVersion = 2;

// Embeddable form: writes / reads the header and the whole character; read_character
// validates everything and throws one-line Errors naming reader.path().
void write_character(BinaryWriter& w, const Character& c);
Character read_character(BinaryReader& r);
void save_character(const std::string& path, const Character& c);  // atomic
Character load_character(const std::string& path);
// True when the file starts with the character magic (cheap sniff; no validation).
bool is_character_file(const std::string& path);

}  // namespace zhskin
