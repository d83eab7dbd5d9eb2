// What a mesh file may make the loader read. An uploaded mesh (LoadOptions::self_contained)
// reads nothing but itself; a local glTF reads external files only inside its own folder.
// Each refusal names the field and the URI as written, and inotify shows that the file it
// pointed at was never opened. Also: messages without data: URIs, directories named as such.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "common/image_io.h"
#include "renderer/mesh.h"
#include "tests/geometry/mesh_test_util.h"
#include "tests/support/open_watch.h"

namespace pb {
namespace {

namespace fs = std::filesystem;
using mesh_test::GltfWriter;
using mesh_test::ScratchDir;
using test_support::OpenWatch;
using ::testing::Contains;
using ::testing::HasSubstr;
using ::testing::Not;

GltfWriter Tetrahedron() { return mesh_test::TetrahedronGltf(); }

std::string Png() {
  const absl::StatusOr<std::vector<unsigned char>> png = EncodePng(Image(2, 2, 3));
  return png.ok() ? std::string(png->begin(), png->end()) : "";
}

// root/outside.bin holds exactly the bytes the mesh's buffer needs, so reading it would
// succeed; the mesh lives in root/mesh/.
class ExternalUriTest : public ::testing::Test {
 protected:
  void SetUp() override {
    outside_ = root_.Write("outside.bin", Tetrahedron().bin());
    folder_ = root_.path() + "/mesh";
    root_.Write("mesh/inside.bin", Tetrahedron().bin());
    root_.Write("mesh/tex.png", Png());
    fs::create_symlink("../outside.bin", folder_ + "/link.bin");
    fs::create_directory_symlink(root_.path(), folder_ + "/up");
  }

  absl::StatusOr<Mesh> LoadWithBufferUri(const std::string& uri, const LoadOptions& options) {
    mesh_path_ = root_.Write("mesh/m.gltf", Tetrahedron().JsonWithBufferUri(uri));
    return LoadMesh(mesh_path_, options);
  }

  ScratchDir root_;
  std::string outside_, folder_, mesh_path_;
};

TEST_F(ExternalUriTest, ABufferInsideTheFolderIsRead) {
  OpenWatch watch;
  watch.Watch(folder_ + "/inside.bin");
  for (const std::string uri : {"inside.bin", "./inside.bin", "sub/../inside.bin", "inside%2Ebin"}) {
    SCOPED_TRACE(uri);
    const absl::StatusOr<Mesh> mesh = LoadWithBufferUri(uri, {});
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    EXPECT_EQ(mesh->num_faces(), 4);
    // The watch sees each read (so its silence below means something).
    EXPECT_EQ(watch.Opens(), 1);
  }
}

TEST_F(ExternalUriTest, EscapingUrisAreRefusedUnread) {
  const std::string abs = outside_;
  struct Case {
    std::string uri, why;
  };
  const std::vector<Case> cases = {
      {"../outside.bin", "climbs out of the mesh's folder"},
      {"%2e%2e/outside.bin", "climbs out"},
      {"%2E%2E%2Foutside.bin", "climbs out"},
      {"..\\outside.bin", "climbs out"},
      {"sub/../../outside.bin", "climbs out"},
      {"./../mesh/../../outside.bin", "climbs out"},
      {abs, "is an absolute path"},
      {"%2F" + abs.substr(1), "is an absolute path"},
      {"file://" + abs, "has a URI scheme"},
      {"file:outside.bin", "has a URI scheme"},
      {"C:/outside.bin", "has a URI scheme"},
      {"link.bin", "leads out of the mesh's folder through a symbolic link"},
      {"up/outside.bin", "through a symbolic link"},
      {"inside.bin%00../outside.bin", "control character"},
  };
  OpenWatch watch;
  watch.Watch(outside_);
  for (const Case& c : cases) {
    SCOPED_TRACE(c.uri);
    const absl::StatusOr<Mesh> mesh = LoadWithBufferUri(c.uri, {});
    ASSERT_FALSE(mesh.ok());
    EXPECT_EQ(mesh.status().code(), absl::StatusCode::kInvalidArgument) << mesh.status();
    const std::string message(mesh.status().message());
    EXPECT_THAT(message, HasSubstr(absl::StrCat(mesh_path_, ": buffers[0].uri \"",
                                                absl::CHexEscape(c.uri), "\": ")));
    EXPECT_THAT(message, HasSubstr(c.why));
    // Neither where it led nor what was there.
    if (c.uri.find(root_.path()) == std::string::npos) {
      EXPECT_THAT(message, Not(HasSubstr(outside_)));
    }
    EXPECT_THAT(message, Not(HasSubstr("bytes")));
    EXPECT_EQ(watch.Opens(), 0);
  }
}

TEST_F(ExternalUriTest, AnEscapingImageIsAnErrorEvenWithoutTextures) {
  GltfWriter w = Tetrahedron();
  w.meshes = {R"({"primitives":[{"attributes":{"POSITION":0},"indices":1,"material":0}]})"};
  w.materials = {R"({"pbrMetallicRoughness":{"baseColorTexture":{"index":0}}})"};
  w.textures = {R"({"source":0})"};
  w.images = {R"({"uri":"../outside.bin"})"};
  const std::string path = root_.Write("mesh/t.glb", w.Glb());
  OpenWatch watch;
  watch.Watch(outside_);
  for (const bool textures : {true, false}) {
    LoadOptions options;
    options.load_textures = textures;
    const absl::StatusOr<Mesh> mesh = LoadMesh(path, options);
    ASSERT_FALSE(mesh.ok());
    EXPECT_THAT(std::string(mesh.status().message()),
                HasSubstr("t.glb: images[0].uri \"../outside.bin\": climbs out"));
  }
  EXPECT_EQ(watch.Opens(), 0);
}

TEST_F(ExternalUriTest, AMissingBufferIsNamed) {
  const absl::StatusOr<Mesh> mesh = LoadWithBufferUri("gone.bin", {});
  ASSERT_FALSE(mesh.ok());
  EXPECT_EQ(mesh.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(mesh.status().message()),
              HasSubstr("buffers[0].uri \"gone.bin\": not found in the mesh's folder"));
  root_.Write("mesh/short.bin", "abc");
  const absl::StatusOr<Mesh> short_file = LoadWithBufferUri("short.bin", {});
  ASSERT_FALSE(short_file.ok());
  EXPECT_THAT(std::string(short_file.status().message()),
              HasSubstr("buffers[0].uri \"short.bin\": the file is 3 bytes, but "
                        "buffers[0].byteLength is 96"));
  fs::create_directory(folder_ + "/dir.bin");
  const absl::StatusOr<Mesh> dir = LoadWithBufferUri("dir.bin", {});
  ASSERT_FALSE(dir.ok());
  EXPECT_THAT(std::string(dir.status().message()), HasSubstr("\"dir.bin\": is a directory"));
}

// The coordinator and renderer name an upload by the client's file name, not their copy.
std::string AsTheClientSeesIt(const absl::Status& status, const std::string& copy) {
  return absl::StrReplaceAll(status.message(), {{copy, "upload.gltf"}});
}

TEST_F(ExternalUriTest, AnUploadReadsNothingButItself) {
  LoadOptions upload;
  upload.self_contained = true;
  OpenWatch watch;
  for (const std::string& file : {outside_, folder_ + "/inside.bin", folder_ + "/tex.png"})
    watch.Watch(file);
  // Even a URI naming a good file beside the upload is refused, in every form.
  for (const std::string uri : {"inside.bin", "./inside.bin", "../outside.bin", "%2e%2e/outside.bin",
                                "link.bin", "file:///etc/hostname", "/etc/hostname",
                                "..\\..\\etc\\hostname"}) {
    SCOPED_TRACE(uri);
    const absl::StatusOr<Mesh> mesh = LoadWithBufferUri(uri, upload);
    ASSERT_FALSE(mesh.ok());
    EXPECT_EQ(mesh.status().code(), absl::StatusCode::kInvalidArgument);
    const std::string message = AsTheClientSeesIt(mesh.status(), mesh_path_);
    EXPECT_EQ(message, absl::StrCat("upload.gltf: buffers[0].uri \"", absl::CHexEscape(uri),
                                    "\": an uploaded mesh must be self-contained (GLB, or data: "
                                    "URIs)"));
  }
  // Images too, in a GLB, with or without textures.
  GltfWriter w = Tetrahedron();
  w.meshes = {R"({"primitives":[{"attributes":{"POSITION":0},"indices":1,"material":0}]})"};
  w.materials = {R"({"pbrMetallicRoughness":{"baseColorTexture":{"index":0}}})"};
  w.textures = {R"({"source":0})"};
  w.images = {R"({"uri":"tex.png"})"};
  const std::string glb = root_.Write("mesh/t.glb", w.Glb());
  for (const bool textures : {true, false}) {
    upload.load_textures = textures;
    const absl::StatusOr<Mesh> mesh = LoadMesh(glb, upload);
    ASSERT_FALSE(mesh.ok());
    EXPECT_THAT(AsTheClientSeesIt(mesh.status(), glb),
                HasSubstr("upload.gltf: images[0].uri \"tex.png\": an uploaded mesh must be "
                          "self-contained"));
  }
  EXPECT_EQ(watch.Opens(), 0);
}

TEST(SelfContainedTest, EmbeddedBuffersAndImagesLoad) {
  ScratchDir dir;
  LoadOptions upload;
  upload.self_contained = true;
  GltfWriter w = Tetrahedron();
  const int view = w.AddBytes(Png());
  w.meshes = {R"({"primitives":[{"attributes":{"POSITION":0},"indices":1,"material":0}]})"};
  w.materials = {R"({"pbrMetallicRoughness":{"baseColorTexture":{"index":0}}})"};
  w.textures = {R"({"source":0})", R"({"source":1})"};
  w.images = {absl::StrCat(R"({"bufferView":)", view, R"(,"mimeType":"image/png"})"),
              absl::StrCat(R"({"uri":"data:image/png;base64,)", absl::Base64Escape(Png()), "\"}")};
  for (const bool binary : {true, false}) {
    SCOPED_TRACE(binary ? "glb" : "gltf");
    const absl::StatusOr<Mesh> mesh =
        LoadMesh(dir.Write(binary ? "e.glb" : "e.gltf", binary ? w.Glb() : w.Json()), upload);
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    EXPECT_TRUE(mesh->base_color.has_value());
    EXPECT_TRUE(mesh->warnings.empty()) << mesh->warnings.front();
  }
}

TEST(SelfContainedTest, AnUploadedObjNeverOpensItsMtl) {
  ScratchDir dir;
  dir.Write("m.mtl", "newmtl paint\nKd 1 0 0\nmap_Kd tex.png\n");
  dir.Write("tex.png", Png());
  const std::string obj = dir.Write(
      "m.obj", "mtllib m.mtl\nusemtl paint\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  OpenWatch watch;
  watch.Watch(dir / "m.mtl");
  watch.Watch(dir / "tex.png");
  LoadOptions upload;
  upload.self_contained = true;
  const absl::StatusOr<Mesh> mesh = LoadMesh(obj, upload);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(watch.Opens(), 0);
  EXPECT_FALSE(mesh->base_color.has_value());
  EXPECT_EQ(mesh->base_color_factor.x, 1.f);  // Kd 1 0 0 was not read
  EXPECT_EQ(mesh->base_color_factor.y, 1.f);
  ASSERT_EQ(mesh->warnings.size(), 1u) << mesh->warnings.back();
  EXPECT_EQ(mesh->warnings[0], obj + ":1: mtllib 'm.mtl' ignored: an uploaded mesh must be "
                                     "self-contained (materials are not read)");

  // Locally the same file reads both.
  const absl::StatusOr<Mesh> local = LoadMesh(obj);
  ASSERT_TRUE(local.ok()) << local.status();
  EXPECT_TRUE(local->base_color.has_value());
  EXPECT_EQ(watch.Opens(), 2);
}

// ------------------------------------------------------------------------ messages, files

TEST(MeshMessageTest, DataUrisAreShortened) {
  ScratchDir dir;
  // Not base64 at all: tinygltf fails to decode it and quotes the whole URI.
  GltfWriter w = Tetrahedron();
  const std::string junk = std::string(128, '!');
  std::string json = w.Json();
  const size_t start = json.find("base64,") + 7;
  json.replace(start, json.find('"', start) - start, junk);  // 128 chars: 96 bytes, as declared
  const absl::StatusOr<Mesh> bad = LoadMesh(dir.Write("b.gltf", json));
  ASSERT_FALSE(bad.ok());
  const std::string message(bad.status().message());
  EXPECT_THAT(message, HasSubstr("b.gltf"));
  EXPECT_THAT(message, HasSubstr("data:application/octet-stream;base64,... ("));
  EXPECT_THAT(message, Not(HasSubstr("!!!!")));

  // An image data URI of a kind that is not read is named by its field.
  w.meshes = {R"({"primitives":[{"attributes":{"POSITION":0},"indices":1,"material":0}]})"};
  w.materials = {R"({"pbrMetallicRoughness":{"baseColorTexture":{"index":0}}})"};
  w.textures = {R"({"source":0})"};
  w.images = {absl::StrCat(R"({"uri":"data:image/webp;base64,)", std::string(4000, 'A'), "\"}")};
  const absl::StatusOr<Mesh> webp = LoadMesh(dir.Write("w.glb", w.Glb()));
  ASSERT_FALSE(webp.ok());
  EXPECT_THAT(std::string(webp.status().message()),
              HasSubstr("w.glb: images[0].uri: data:image/webp;base64,... (4023 bytes) is a data: "
                        "URI of a kind that is not read"));
  EXPECT_THAT(std::string(webp.status().message()), Not(HasSubstr("AAAA")));

  // The JSON parser quotes what it last read: a raw newline inside the data URI.
  std::string broken = Tetrahedron().Json();
  broken.insert(broken.find("base64,") + 40, "\n");
  const absl::StatusOr<Mesh> parse = LoadMesh(dir.Write("p.gltf", broken));
  ASSERT_FALSE(parse.ok());
  EXPECT_THAT(std::string(parse.status().message()), HasSubstr("p.gltf: JSON: "));
  EXPECT_THAT(std::string(parse.status().message()),
              HasSubstr("data:application/octet-stream;base64,... ("));
}

TEST(MeshMessageTest, BufferDataUriOfTheWrongSizeIsNamed) {
  ScratchDir dir;
  std::string json = Tetrahedron().Json();
  json = absl::StrReplaceAll(json, {{R"("byteLength":96,"uri")", R"("byteLength":100,"uri")"}});
  const absl::StatusOr<Mesh> mesh = LoadMesh(dir.Write("s.gltf", json));
  ASSERT_FALSE(mesh.ok());
  EXPECT_THAT(std::string(mesh.status().message()),
              HasSubstr("s.gltf: buffers[0].uri: the data: URI holds 96 bytes, but "
                        "buffers[0].byteLength is 100"));
}

TEST(MeshFileTest, DirectoriesAndSpecialFilesAreNamedAsSuch) {
  ScratchDir dir;
  for (const std::string name : {"d.obj", "d.gltf", "d.glb"}) {
    fs::create_directory(dir / name);
    const absl::StatusOr<Mesh> mesh = LoadMesh(dir / name);
    ASSERT_FALSE(mesh.ok());
    EXPECT_EQ(mesh.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_EQ(mesh.status().message(), (dir / name) + ": is a directory, not a mesh file");
  }
  // A FIFO would block a reader forever; it is refused before it is opened.
  ASSERT_EQ(mkfifo((dir / "p.obj").c_str(), 0600), 0);
  const absl::StatusOr<Mesh> fifo = LoadMesh(dir / "p.obj");
  ASSERT_FALSE(fifo.ok());
  EXPECT_THAT(std::string(fifo.status().message()), HasSubstr("p.obj: is not a regular file"));
  const absl::StatusOr<Mesh> missing = LoadMesh(dir / "none.obj");
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(missing.status().message()), HasSubstr("none.obj: mesh file not found"));
}

}  // namespace
}  // namespace pb
