// A file of the given text in the temp folder, for the config and CLI tests; returns its path.
// prefix keeps each test file's names apart.
#pragma once

#include <filesystem>
#include <fstream>
#include <string>

namespace pi2rh::test {

inline std::string write_temp_file(const std::string& prefix, const std::string& name,
                                   const std::string& text) {
  const std::string p = (std::filesystem::temp_directory_path() / (prefix + name)).string();
  std::ofstream(p) << text;
  return p;
}

}  // namespace pi2rh::test
