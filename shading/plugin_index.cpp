#include "shading/plugin_index.h"

#include <spangle/plugin.h>

#include <elf.h>

#include <cstring>
#include <fstream>

namespace spangle {

namespace {

/// Reads `n` bytes at `off` of a file of `size` bytes; false if out of range.
bool readAt(std::ifstream& in, uint64_t size, uint64_t off, void* out, uint64_t n) {
  if (off > size || n > size - off) return false;
  in.seekg(std::streamoff(off));
  in.read(static_cast<char*>(out), std::streamsize(n));
  return bool(in);
}

}  // namespace

bool isPluginName(const std::string& name) {
  if (name.empty() || name.size() > 255 || name.find("..") != std::string::npos) return false;
  for (unsigned char c : name)
    if (c < 0x20 || c == 0x7f || c == '/' || c == '\\') return false;
  return true;
}

bool wholeSharedLibrary(const std::string& path, std::string* why) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) return *why = "cannot be read", false;
  const uint64_t size = uint64_t(in.tellg());
  Elf64_Ehdr eh;
  if (!readAt(in, size, 0, &eh, sizeof eh) || std::memcmp(eh.e_ident, ELFMAG, SELFMAG) != 0)
    return *why = "not an ELF file", false;
  if (eh.e_ident[EI_CLASS] != ELFCLASS64 || eh.e_ident[EI_DATA] != ELFDATA2LSB || eh.e_type != ET_DYN)
    return *why = "not a 64-bit little-endian shared library", false;
  if (eh.e_phentsize != sizeof(Elf64_Phdr) || eh.e_phnum == 0) return *why = "no program headers", false;
  std::vector<Elf64_Phdr> ph(eh.e_phnum);
  if (!readAt(in, size, eh.e_phoff, ph.data(), uint64_t(eh.e_phnum) * sizeof(Elf64_Phdr)))
    return *why = "cut short (its program headers are missing)", false;
  for (const Elf64_Phdr& p : ph)
    if ((p.p_type == PT_LOAD || p.p_type == PT_DYNAMIC) && (p.p_offset > size || p.p_filesz > size - p.p_offset))
      return *why = "cut short (a segment ends past the end of the file)", false;
  if (eh.e_shnum > 0 && (eh.e_shentsize != sizeof(Elf64_Shdr) || eh.e_shoff > size ||
                         uint64_t(eh.e_shnum) * sizeof(Elf64_Shdr) > size - eh.e_shoff))
    return *why = "cut short (its section headers are missing)", false;
  return true;
}

std::optional<std::vector<PluginIndexEntry>> readPluginIndex(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) return std::nullopt;
  const uint64_t size = uint64_t(in.tellg());
  Elf64_Ehdr eh;
  if (!readAt(in, size, 0, &eh, sizeof eh)) return std::nullopt;
  if (std::memcmp(eh.e_ident, ELFMAG, SELFMAG) != 0 || eh.e_ident[EI_CLASS] != ELFCLASS64 ||
      eh.e_ident[EI_DATA] != ELFDATA2LSB || eh.e_shentsize != sizeof(Elf64_Shdr) || eh.e_shnum == 0 ||
      eh.e_shstrndx >= eh.e_shnum)
    return std::nullopt;
  std::vector<Elf64_Shdr> sh(eh.e_shnum);
  if (!readAt(in, size, eh.e_shoff, sh.data(), uint64_t(eh.e_shnum) * sizeof(Elf64_Shdr))) return std::nullopt;
  const Elf64_Shdr& strs = sh[eh.e_shstrndx];
  if (strs.sh_type == SHT_NOBITS || strs.sh_size > (1u << 20)) return std::nullopt;
  std::string names(strs.sh_size, '\0');
  if (!readAt(in, size, strs.sh_offset, names.data(), strs.sh_size)) return std::nullopt;
  for (const Elf64_Shdr& s : sh) {
    if (s.sh_name >= names.size() || std::strncmp(names.c_str() + s.sh_name, SPANGLE_INDEX_SECTION,
                                                  names.size() - s.sh_name) != 0)
      continue;
    if (s.sh_type == SHT_NOBITS || s.sh_size > (1u << 20)) return std::nullopt;
    std::vector<char> bytes(s.sh_size);
    if (!readAt(in, size, s.sh_offset, bytes.data(), s.sh_size)) return std::nullopt;
    // Records from several objects may be padded apart: look for each
    // record's magic at every 8-byte boundary.
    std::vector<PluginIndexEntry> out;
    for (size_t off = 0; off + sizeof(SpIndexRecord) <= bytes.size();) {
      SpIndexRecord r;
      std::memcpy(&r, bytes.data() + off, sizeof r);
      if (r.magic != SPANGLE_INDEX_MAGIC) {
        off += 8;
        continue;
      }
      r.name[sizeof r.name - 1] = '\0';
      out.push_back(PluginIndexEntry{r.kind, r.name});
      off += sizeof r;
    }
    return out;
  }
  return std::nullopt;
}

}  // namespace spangle
