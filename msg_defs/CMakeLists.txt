cmake_minimum_required(VERSION 3.21)  # 3.21: DIRECTORY property IMPORTED_TARGETS
project(gpi_ros_interfaces)

# Builds the same way with colcon on a normal ROS 2 install and with plain cmake
# against the ROS 2 PyPI wheels installed in a virtualenv (see the top-level Makefile).

if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

# Every interface definition in msg/ and srv/ (sorted, relative paths).
file(GLOB _msg_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg")
file(GLOB _srv_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/srv/*.srv")
list(SORT _msg_files)
list(SORT _srv_files)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${_msg_files}
  ${_srv_files}
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)

# --- Work-around for the ROS 2 PyPI wheels ---------------------------------------
# The wheels' share/<pkg>/cmake/export_<pkg>__rosidl_generator_pyExport.cmake files
# hard-code the Python and NumPy include directories of the machine that built them
# (/opt/python/cp311-cp311/...). CMake refuses imported targets whose
# INTERFACE_INCLUDE_DIRECTORIES do not exist ("includes non-existent path").
# Replace only the entries that do not exist by this interpreter's include dirs.
# On a normal ROS 2 install every listed directory exists and nothing changes.
# (Done at the end: rosidl_generate_interfaces imports more targets itself; the
# existence check happens only at generate time, after this file has been read.)
function(_gpi_ros_fix_imported_include_dirs)
  get_property(_targets DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  set(_py_inc "")
  set(_np_inc "")
  set(_probed FALSE)
  foreach(_tgt IN LISTS _targets)
    get_target_property(_dirs ${_tgt} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_new "")
    set(_changed FALSE)
    foreach(_d IN LISTS _dirs)
      if(_d MATCHES "^\\$<" OR EXISTS "${_d}")
        list(APPEND _new "${_d}")
        continue()
      endif()
      if(NOT _probed)
        set(_probed TRUE)
        if(Python3_EXECUTABLE)
          set(_py "${Python3_EXECUTABLE}")
        else()
          find_package(Python3 REQUIRED COMPONENTS Interpreter)
          set(_py "${Python3_EXECUTABLE}")
        endif()
        execute_process(
          COMMAND "${_py}" -c "import sysconfig; print(sysconfig.get_paths()['include'])"
          OUTPUT_VARIABLE _py_inc OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _rc1)
        execute_process(
          COMMAND "${_py}" -c "import numpy; print(numpy.get_include())"
          OUTPUT_VARIABLE _np_inc OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _rc2)
        if(NOT _rc1 EQUAL 0)
          set(_py_inc "")
        endif()
        if(NOT _rc2 EQUAL 0)
          set(_np_inc "")
        endif()
      endif()
      set(_changed TRUE)
      if(_d MATCHES "numpy" AND _np_inc)
        list(APPEND _new "${_np_inc}")
      elseif(_d MATCHES "include/python" AND _py_inc)
        list(APPEND _new "${_py_inc}")
      endif()
      # Any other non-existent entry is dropped.
    endforeach()
    if(_changed)
      list(REMOVE_DUPLICATES _new)
      message(STATUS "gpi_ros_interfaces: ${_tgt}: replaced non-existent include dirs "
        "'${_dirs}' by '${_new}'")
      set_target_properties(${_tgt} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_new}")
    endif()
  endforeach()
endfunction()

ament_package()

_gpi_ros_fix_imported_include_dirs()
