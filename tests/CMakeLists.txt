# One doctest executable per component; each links only the library it tests.
file(GLOB _folder_lists RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/*/CMakeLists.txt)
foreach(_f ${_folder_lists})
  get_filename_component(_dir ${_f} DIRECTORY)
  add_subdirectory(${_dir})
endforeach()
